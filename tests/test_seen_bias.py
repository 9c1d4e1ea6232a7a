"""A seen ribbon's diffusion is corrected by the bias it shows on the twin's replay (docs/twin.md, section 5):
the replay is the recording's run when the twin is its plant, and the correction takes the bias out in the
variance."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from support.rendered import identify_rendered
from swarmbus_plugins.simulator import fitter, identify
from swarmbus_plugins.simulator.identify import Detections
from swarmbus_plugins.simulator.seen_bias import corrected, replay_arena, replay_rendered

from swarmbus.config.profile import load_raw

IDENTIFY = Path(__file__).resolve().parents[1] / "profiles" / "rig" / "identify.toml"


def test_the_correction_takes_the_twins_excess_out_of_the_variance():
    # a diffusion read 4 where its twins of 4 read 5 and sqrt(23): the excess, 9 and 7 um^2/s, 8 on average, is
    # taken out of 16, leaving sqrt(8)
    q = {"noise_um_sqrt_s": 4.0, "slip_max_um_s": 6.0}
    se = {"noise_um_sqrt_s": 0.5, "slip_max_um_s": 1.0}
    twins = [{"noise_um_sqrt_s": 5.0, "slip_max_um_s": 4.0}, {"noise_um_sqrt_s": math.sqrt(23.0)}]
    assert corrected(q, twins, [se, se]) == {"noise_um_sqrt_s": pytest.approx(math.sqrt(8.0))}  # not the slip
    # twins that read low raise the read
    assert corrected({"noise_um_sqrt_s": 2.0}, [{"noise_um_sqrt_s": 1.0}], [se])["noise_um_sqrt_s"] == (
        pytest.approx(math.sqrt(7.0)))
    # an excess beyond the read leaves nothing (0, not an imaginary diffusion)
    one, err = {"noise_um_sqrt_s": 1.0}, {"noise_um_sqrt_s": 0.3}
    assert corrected(one, [{"noise_um_sqrt_s": 2.0}], [err]) == {"noise_um_sqrt_s": 0.0}
    # a twin that could not read it (an infinite error) does not count; with none, the read stays as it was
    assert corrected(one, [{"noise_um_sqrt_s": 2.0}, {"noise_um_sqrt_s": 9.0}],
                     [err, {"noise_um_sqrt_s": math.inf}]) == corrected(one, [{"noise_um_sqrt_s": 2.0}], [err])
    assert corrected(one, [{"noise_um_sqrt_s": 2.0}], [{"noise_um_sqrt_s": math.inf}]) == {}


def test_the_replay_arena_holds_the_track_and_keeps_the_flows_period():
    det = Detections(np.array([0.0, 0.1, 0.2]), np.array([400.0, 2600.0, np.nan]), np.array([300.0, 2700.0, 0.0]),
                     np.zeros(3), np.array([False, False, True]))
    world, (dx, dy) = replay_arena(det, 1800.0, 1500.0)  # a margin of 1500 um
    assert (dx, dy) == (1800.0, 1800.0)  # 1100 and 1200 um needed, a whole period taken
    assert world.size_um == (2600.0 + 1800.0 + 1500.0, 2700.0 + 1800.0 + 1500.0)


@pytest.mark.timeout(300)
def test_a_twin_that_is_the_plant_replays_the_recording(tmp_path):
    # Without any noise, the plant replayed under its own recorded commands from its first detected pose runs
    # the recording's course: the commands act when they acted, seen by the same camera and detector.
    quiet = {"heading_noise_rad_sqrt_s": 0.0, "noise_um_sqrt_s": 0.0, "slip_max_um_s": 0.0, "end_exchange_um": 0.0,
             "mobility_std": 0.0, "mobility_patch_std": 0.0, "length_std": 0.0}
    profile = tmp_path / "quiet.toml"
    profile.write_text(f'extends = "{IDENTIFY}"\n\n[nodes.sim.params]\n'
                       + "".join(f"{k} = {v}\n" for k, v in quiet.items()))
    _, rec, sim = identify_rendered(profile, duration_s=60.0)
    blob = fitter.blob_params(load_raw(profile)["nodes"])
    cmd, replayed = replay_rendered(rec.commands, rec.detections, sim, blob)
    np.testing.assert_array_equal(cmd.alpha_rad, rec.commands.alpha_rad)  # as recorded, in time order
    d = rec.detections
    assert len(replayed.t_s) == len(d.t_s)
    np.testing.assert_allclose(replayed.t_s, d.t_s, atol=1e-6)
    dx, dy = replayed.x_um - d.x_um, replayed.y_um - d.y_um
    travelled = np.hypot(np.diff(d.x_um), np.diff(d.y_um)).sum()
    assert travelled > 600.0 and not replayed.lost.any()
    # the start is the detected centre, 2-3 um off the reference point it stands for; from there the replay
    # keeps to the recording within the detector's own offsets (p95 3.1 um; with the commands acting a frame
    # late, 5.8)
    apart = np.hypot(dx - dx[0], dy - dy[0])
    assert np.percentile(apart, 95) < 4.5 and apart.max() < 6.0, (np.percentile(apart, 95), apart.max())


@pytest.mark.timeout(600)  # one rendered identification run, its fit, two replays and the re-read: some 70 s
def test_the_fit_on_a_rendered_rig_corrects_its_diffusion_toward_the_truth():
    # The rendered paper rig's 5-minute identification run (its diffusion 1 um/sqrt(s)), fitted as `swarmbus fit`
    # fits it: the diffusion as read lies 1.7 um/sqrt(s) above the truth, and the correction by the bias its
    # twins show brings it nearer, within its error; beside it the slip, read 13 % low beside the read
    # diffusion on rendered variants, is read again, within its error of the truth; the note says by how much,
    # and the fit tells its progress stage by stage.
    plant, rec, _ = identify_rendered(IDENTIFY)
    seen: list = []

    def spy(cmd, det, opt):
        r = identify.fit(cmd, det, opt)
        seen.append(r)
        return r

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(fitter, "fit", spy)
        stages: list[str] = []
        result, _ = fitter.fit_on_base(rec.commands, rec.detections, load_raw(IDENTIFY)["nodes"],
                                       {"progress": stages.append})
    # each stage of the most-of-a-minute fit is told as it starts, one per fit made
    assert stages[0] == "identifying the plant" and "(2 of 2)" in stages[2] and "again" in stages[3], stages
    assert len(stages) == len(seen) == 4
    truth = plant.model.noise_um_sqrt_s
    read, corrected_value = seen[0].values["noise_um_sqrt_s"], result.values["noise_um_sqrt_s"]
    assert read > truth + 1.0, read
    assert abs(corrected_value - truth) < abs(read - truth), (read, corrected_value)
    assert abs(corrected_value - truth) < 2.0 * result.stderr["noise_um_sqrt_s"]
    assert any("noise_um_sqrt_s 2.73 -> " in n and "(its twins of 2.73 read" in n for n in result.notes), result.notes
    first = seen[0].values["slip_max_um_s"]
    again = result.values["slip_max_um_s"]
    assert again > first, (first, again)
    assert abs(again - plant.model.slip_max_um_s) < 2.0 * result.stderr["slip_max_um_s"], again
    assert abs(result.values["end_exchange_um"] - plant.model.end_exchange_um) < 2.0 * result.stderr["end_exchange_um"]
    assert seen[-1].values["slip_max_um_s"] == again  # the last fit is the read beside the corrected diffusion
    assert any(f"beside that diffusion the slip and the end exchange are read again (slip_max_um_s {first:.3g} -> "
               f"{again:.3g}" in n for n in result.notes), result.notes
