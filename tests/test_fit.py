"""Plant identification (`swarmbus fit`): parameter recovery on a few random plants, the command line end to end
on real MCAP files, and its errors on recordings it cannot use.

The recovery here is the suite's guard (it fails when the fit breaks); the proof on 20+ fresh plants, with the
per-quantity table, is ``tools/bench_fit.py --recovery 20``, and the predictive check (the twin's distance
error under the same controller) is ``tools/bench_fit.py --predictive`` (docs/twin.md, section 5). The
tolerances are tests/support/plants.TOLERANCES, the same in both.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.plants import (
    Plant,
    Record,
    busy_detector,
    draw_plant,
    excite,
    glitching_detector,
    recovery,
    write_mcap,
)
from swarmbus_plugins.detectors.truth import TruthDetector
from swarmbus_plugins.simulator.fitter import (
    base_simulator,
    detection_rate_notes,
    fit_simulator,
    twin_detector_faults,
)
from swarmbus_plugins.simulator.identify import (
    NOISE,
    Commands,
    FitOptions,
    FitResult,
    _diffusion,
    _diffusion_error,
    _Growth,
    _jitter,
    bound_notes,
    driven_s,
    fit,
    frame_grid,
    glitches,
    grid_substep,
    heading_share_doubt,
    latency_block_spread,
    latency_trade,
    mobility_path,
    model_error_floor,
    model_theta,
    noisy_turn_notes,
    position_jitter,
    sample_std_error,
    short_recording_notes,
    slip_bias_share,
    span_variance_share,
    speed_curve_mobility_share,
)
from swarmbus_plugins.simulator.node import Simulator, swarm_model
from swarmbus_plugins.simulator.physics import SwarmModel
from swarmbus_plugins.simulator.twin import whole_mobility_law

from swarmbus.cli.fit import recorded_arrays
from swarmbus.config.profile import load_raw
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.params import build_params

ROOT = Path(__file__).resolve().parents[1]
SWARMBUS = str(Path(sys.executable).parent / "swarmbus")
#: Plants of the recovery benchmark's former fresh set (never used to develop the fit), one with a binding
#: turn cap; the fit's development seeds are 1000-1019.
PLANTS = (2005, 2000)
RECORDING_S = 150.0


@pytest.fixture(scope="module")
def recoveries():
    out = []
    for seed in PLANTS:
        plant = draw_plant(seed)
        rec = excite(plant, seed, RECORDING_S)
        out.append((plant, rec, fit(rec.commands, rec.detections)))
    return out


def assert_recovered(plant: Plant, rec: Record, r: FitResult) -> None:
    """Every quantity of one fit within its tolerance (tests/support/plants.TOLERANCES), the misses listed."""
    failures = [f"{name}: error {err:.3g} > {limit:.3g}" for name, (err, limit) in recovery(plant, rec, r).items()
                if not err <= limit]
    assert not failures, "\n".join(failures)


@pytest.mark.timeout(600)  # a few fits: some 20 s on an idle machine
def test_parameters_are_recovered_within_their_tolerances(recoveries):
    failures = []
    for plant, rec, r in recoveries:
        for name, (err, limit) in recovery(plant, rec, r).items():
            if not err <= limit:
                failures.append(f"plant {plant}: {name}: error {err:.3g} > {limit:.3g}")
        assert all(np.isfinite(v) and v >= 0 for v in r.stderr.values())
    assert not failures, "\n".join(failures)


@pytest.mark.timeout(600)  # one fit: some 10 s on an idle machine
def test_a_camera_whose_frame_period_the_substep_does_not_divide_is_fitted_as_well():
    """A 20-fps camera's 0.05 s is 2.5 of the fit's 0.02-s substeps. The model must still step from one detection
    to the next: at 0.04 s per detection it read v_max 15-19 % low and the latency 0.16-0.21 s long."""
    assert grid_substep(0.05, 0.02) == pytest.approx(0.025)
    assert grid_substep(1.0 / 30.0, 0.02) == pytest.approx(1.0 / 60.0)
    assert grid_substep(0.1, 0.02) == 0.02
    plant = draw_plant(PLANTS[0])
    rec = excite(plant, PLANTS[0], RECORDING_S, fps=20.0)
    r = fit(rec.commands, rec.detections)
    assert_recovered(plant, rec, r)


def test_the_frame_grid_holds_every_detection_of_a_busy_detector():
    """A 30-fps camera running 0.07 % fast for 5 minutes, 60 % of its frames dropped and every detection stamped
    up to 5 ms off its frame, counted from the epoch: every detection must land on its own frame. The stamps'
    median difference read two frames, and a median period's error of a ten-thousandth puts the last frames a
    third of a period off."""
    rng = np.random.default_rng(11)
    period = 1.0007 / 30.0
    frames = np.flatnonzero(rng.random(9000) >= 0.6)
    t = 1.7e9 + frames * period + rng.uniform(-0.005, 0.005, len(frames))
    origin, found = frame_grid(t)
    assert found == pytest.approx(period, rel=1e-5)
    assert np.array_equal(np.rint((t - origin) / found) - np.rint((t[0] - origin) / found), frames - frames[0])
    regular = np.arange(3000) * 0.1
    assert frame_grid(regular) == (0.0, float(np.median(np.diff(regular))))


@pytest.mark.timeout(600)  # one fit: some 5 s on an idle machine
def test_a_recording_by_a_busy_detector_is_fitted_as_well():
    """60 % of the frames dropped and the rest stamped up to 5 ms off: the jitter, told from the motion by the
    errors of detections up to five frames apart, read 0 where only whole runs of frames counted."""
    plant = draw_plant(PLANTS[1])
    rec = busy_detector(excite(plant, PLANTS[1], RECORDING_S), 0.6, 0.005, 5)
    r = fit(rec.commands, rec.detections)
    assert_recovered(plant, rec, r)
    assert not any(n.startswith("the recording could not tell") for n in r.notes), r.notes
    assert r.detector["dropped_share"] == pytest.approx(0.6, abs=0.03)  # for the twin's detector to drop as many


@pytest.mark.timeout(600)  # one fit: some 5 s on an idle machine
def test_noise_the_recording_cannot_tell_from_the_motion_is_said_to_be_unread(tmp_path):
    """With 85 % of the frames dropped, too few detections lie on consecutive frames to read the noise: the fit
    says which it could not read, every error is a number or unknown (the speed curve's was nan), the twin
    keeps the base's noise rather than none, and its detector drops as many frames."""
    plant = draw_plant(PLANTS[1])
    rec = busy_detector(excite(plant, PLANTS[1], RECORDING_S), 0.85, 0.0, 5)
    write_mcap(rec, tmp_path / "busy.mcap")
    base = {"sim": {"plugin": "simulator", "params": {"gamma_m_rad": 1.0}},
            "detector": {"plugin": "truth", "params": {"noise_um": 2.0}}}
    fitted = fit_simulator(*recorded_arrays(tmp_path / "busy.mcap"), base, {})
    note = [n for n in fitted.notes if n.startswith("the recording could not tell")]
    assert len(note) == 1 and all(name in note[0] for name in NOISE), fitted.notes
    assert not any(math.isnan(se) for se in fitted.stderr.values()), fitted.stderr
    assert "noise_um" not in fitted.nodes["detector"]
    assert fitted.nodes["detector"]["dropped_share"] == pytest.approx(0.85, abs=0.03)
    sim = fitted.nodes["sim"]
    assert (sim["noise_um_sqrt_s"], sim["mobility_std"]) == (SwarmModel().noise_um_sqrt_s, SwarmModel().mobility_std)


@pytest.mark.timeout(600)  # one fit: some 5 s on an idle machine
def test_a_rendered_twins_camera_drops_as_many_frames_as_the_rigs_detector(tmp_path):
    """On a rendered base (the identification profile's, with the blob detector) the twin's camera drops the
    frames the rig's detector dropped, and the fit says where that is set."""
    plant = draw_plant(PLANTS[1])
    rec = busy_detector(excite(plant, PLANTS[1], RECORDING_S), 0.6, 0.0, 5)
    write_mcap(rec, tmp_path / "busy.mcap")
    nodes = load_raw(ROOT / "profiles" / "rig" / "identify.toml")["nodes"]
    fitted = fit_simulator(*recorded_arrays(tmp_path / "busy.mcap"), nodes, {})
    assert fitted.nodes["sim"]["camera_drop_share"] == pytest.approx(0.6, abs=0.03)
    assert any("nodes.sim.params.camera_drop_share" in n for n in fitted.notes), fitted.notes
    build_params(Simulator, {**nodes["sim"]["params"], **fitted.nodes["sim"]}, where="nodes.sim.params")


@pytest.mark.timeout(600)  # one fit: some 5 s on an idle machine
def test_detections_off_the_swarms_track_are_left_out():
    """A detector that takes something else for the swarm on 5 % of the frames (50-300 um off): those detections
    are left out, and said to be, and the plant is read as well as without them (left in, they read v_max 38 %
    off and the diffusion 4.7 um/sqrt(s) off). On the recording without them, none is flagged. A detector that
    sends no position for 1 % of the frames without marking them lost does not hide them (the spread's nan did)."""
    plant = draw_plant(PLANTS[1])
    clean = excite(plant, PLANTS[1], RECORDING_S)
    d = clean.detections
    assert not glitches(d.t_s, d.x_um, d.y_um)[0].any()
    rec = glitching_detector(clean, 0.05, 3)
    x = rec.detections.x_um.copy()
    x[np.random.default_rng(4).random(len(x)) < 0.01] = np.nan
    rec = replace(rec, detections=replace(rec.detections, x_um=x))
    r = fit(rec.commands, rec.detections)
    assert_recovered(plant, rec, r)
    assert any("jumped off the swarm's track" in n for n in r.notes), r.notes
    assert r.detector["glitch_share"] == pytest.approx(0.05, abs=0.01)  # for the twin's detector to glitch so
    assert r.detector["glitch_um"] == pytest.approx(175.0, abs=25.0)  # the median of 50-300 um


@pytest.mark.timeout(600)  # one fit: some 10 s on an idle machine
def test_a_latency_beyond_the_grids_first_span_is_read():
    """A slow rig's delay from camera to field (0.8 s) lies beyond the latency grid's first 0.6 s: the grid goes on
    (ending there, it read 0.59 +- 0.03 s, and the lags took the rest)."""
    assert FitOptions().latency_span_s < 0.8 < FitOptions().latency_max_s
    plant = replace(draw_plant(PLANTS[0]), latency_s=0.8)
    rec = excite(plant, PLANTS[0], RECORDING_S)
    r = fit(rec.commands, rec.detections)
    assert_recovered(plant, rec, r)


def test_a_twins_detector_gets_the_faults_the_recording_showed_within_what_it_allows():
    """The twin's truth detector drops and glitches as the recording's detector did, from 0.5 % on; a share
    beyond what the detector allows is set at its bound, so that the twin profile loads."""
    assert twin_detector_faults({"dropped_share": 0.0, "glitch_share": 0.002, "glitch_um": 80.0}) == {}
    assert twin_detector_faults({"dropped_share": 0.3, "glitch_share": 0.05, "glitch_um": 120.0}) == {
        "dropped_share": 0.3, "glitch_share": 0.05, "glitch_um": 120.0}
    most = twin_detector_faults({"dropped_share": 0.99, "glitch_share": 0.8, "glitch_um": 60.0})
    params = build_params(TruthDetector, most, where="nodes.detector.params")
    assert (params.dropped_share, params.glitch_share) == (0.95, 0.5)


def test_a_twin_detecting_at_another_rate_than_the_recording_is_told_so():
    """The fit reads the plant at the camera's rate, but the twin's loop runs at the base's: a 20-fps recording on
    a 10-fps base says so and names the key; a recording at the base's rate (within 5 %) gets no note."""
    twenty = np.arange(0.0, 300.0, 0.05)
    note = detection_rate_notes(twenty, 10.0, "nodes.sim.params.camera_fps")
    assert len(note) == 1 and "20 times a second" in note[0] and "nodes.sim.params.camera_fps to 20" in note[0]
    assert detection_rate_notes(np.arange(0.0, 300.0, 0.102), 10.0, "nodes.sim.rate_hz") == []
    # a 10-fps camera whose detector dropped 60 % of the frames: the camera's rate, not the detections' interval
    busy = np.arange(0.0, 300.0, 0.1)[np.random.default_rng(2).random(3000) >= 0.6]
    assert detection_rate_notes(busy, 10.0, "nodes.sim.rate_hz") == []


def test_the_printed_errors_cover_the_truth(recoveries):
    """A recording gives v_max times its day's mean mobility, and an exponent that took the mobility's drift
    along where the pitches followed it; the twin's curve is the long-run one, so the errors count both (the
    sandwich alone put plant 2000's v_max 3 errors off). The fit's model is not the plant and biases every
    estimate by a few per cent, whatever the recording's length, so every error holds that floor too (and the
    turn cap, the latency and the heading lag the heading noise's share, and the delays the noisy turns' share)."""
    for plant, _, r in recoveries:
        for name, truth in plant.truth().items():
            assert r.stderr[name] >= model_error_floor(name, r.values)
            assert abs(r.values[name] - truth) <= 3.0 * r.stderr[name], (
                f"plant {plant}: {name} {r.values[name]:.3f} +- {r.stderr[name]:.3f}, truth {truth:.3f}")


def test_a_parameter_traded_against_the_latency_moves_along_its_profile():
    """The heading lag that a longer latency shortens (plant 1008: 0.55 s for 0.68 beside 0.21 s for 0.10)
    moves along the latency's profile by the trade's slope, near the best point only, and so gets the
    latency's error in its own."""
    grid = np.arange(10) * 0.02
    thetas = np.zeros((10, 8))
    thetas[:, 0] = 0.8 - grid  # the heading lag: -1 s per s of latency
    thetas[:, 4] = 0.3 + 0.5 * grid  # the speed lag: +0.5
    thetas[:, 2] = 40.0
    thetas[8:, 2] = 60.0  # far from the best point: not in its slope
    slopes = latency_trade(grid, thetas, best=3)
    assert slopes[0] == pytest.approx(-1.0)
    assert slopes[4] == pytest.approx(0.5)
    assert slopes[2] == pytest.approx(0.0)
    assert not latency_trade(grid[:2], thetas[:2], best=0).any()  # too few points for a slope


def test_the_latencys_bootstrap_spread_grows_where_a_few_windows_carry_the_profile():
    """Each window's cost is a parabola in the latency about its own best value: the profile's minimum is their
    mean, and its block-bootstrap spread the mean's standard error. Where five windows of 240 hold most of the
    preference (plant 6582: 20 of 443 windows held 96 % of the cost's preference for the wrong latency), the
    spread is that of how many of them a resample draws, several times larger."""
    rng = np.random.default_rng(3)
    grid, best = np.arange(0.0, 0.42, 0.02), rng.normal(0.2, 0.05, 240)
    block = np.arange(240) // 8  # 4-s blocks of windows 0.5 s apart
    even = latency_block_spread(grid, (grid[:, None] - best) ** 2, block)
    assert even == pytest.approx(0.05 / np.sqrt(240), rel=0.3)
    few = np.array([10, 50, 90, 130, 170])
    weight, skewed = np.ones(240), best.copy()
    weight[few], skewed[few] = 100.0, 0.3
    assert latency_block_spread(grid, weight * (grid[:, None] - skewed) ** 2, block) > 3.0 * even
    assert latency_block_spread(grid, (grid[:, None] - best) ** 2, np.arange(240) // 60) is None  # 4 blocks


def test_the_fit_predicts_the_held_out_part_better_than_constant_velocity(recoveries):
    for _, _, r in recoveries:
        p = r.prediction
        assert p["one_step_rms_um"] < p["one_step_baseline_rms_um"]
        assert p["horizon_rms_um"] < 0.5 * p["horizon_baseline_rms_um"]


@pytest.mark.timeout(300)
def test_a_diffusion_fitted_at_zero_keeps_an_uncertainty():
    """A swarm without diffusion, seen with 4 um of jitter: the fit reads 0, and its error must still say how
    large a diffusion the recording could hide (replicates bounded at 0 had reported 0 +- 0)."""
    seed = PLANTS[0]
    drawn = draw_plant(seed)
    plant = Plant(replace(drawn.model, noise_um_sqrt_s=0.0, mobility_std=0.0), drawn.latency_s, 4.0)
    rec = excite(plant, seed, RECORDING_S)
    r = fit(rec.commands, rec.detections)
    q, se = r.values["noise_um_sqrt_s"], r.stderr["noise_um_sqrt_s"]
    assert q <= 3 * se
    assert 0.1 <= se <= 2.0, f"diffusion {q:.2f} +- {se:.2f} um/sqrt(s)"


@pytest.mark.parametrize("span_s", [114.0, 227.0])
def test_a_drifting_mobilitys_spread_over_a_recording_is_the_share_of_its_long_run_that_is_allowed_for(span_s):
    """A mobility drifting with a 20-s correlation time, seen as 2-s windows' means about the recording's own
    mean, shows only part of its long-run variance (the twin's): the share must be the one the fit divides
    out, within 5 %. Before, the fit reported the recording's spread, 10 % (5 minutes) to 16 % (150 s) under
    the long run's std."""
    rng = np.random.default_rng(4)
    dt, tau, window = 0.1, 20.0, 2.0
    n, runs = int(span_s / dt), 600
    a = math.exp(-dt / tau)
    z = np.empty((runs, n))
    z[:, 0] = rng.standard_normal(runs)
    for k in range(1, n):
        z[:, k] = a * z[:, k - 1] + math.sqrt(1 - a * a) * rng.standard_normal(runs)
    per = int(window / dt)
    means = z[:, : n // per * per].reshape(runs, -1, per).mean(axis=2)
    shown = float(np.mean(np.var(means, axis=1)))
    assert shown == pytest.approx(span_variance_share(span_s, window, tau), rel=0.05)
    assert span_variance_share(span_s, window, 0.0) == 1.0


def test_a_std_read_from_a_few_values_has_an_error_that_covers_its_long_run():
    """The mobility std's printed error is that of the swarm's long-run std, read from the recording's few
    independent values of the factor (a 5-minute recording spans about 6 of a 20-s mobility's). The truth must
    lie within one error of the reading at least as often as a normal's 68 %: a large sample's 1 / sqrt(2 n)
    covered it 64-67 % of the time from 3 to 8 values (plant 6838's 0.145 read 0.062 +- 0.019)."""
    rng = np.random.default_rng(1)
    for n in (3, 5, 8):
        read = np.sqrt(rng.chisquare(n, 20000) / n)  # a unit std read from n values
        assert np.mean(np.abs(read - 1.0) <= sample_std_error(n) * read) >= 0.683, n
    assert sample_std_error(1000) == pytest.approx(1 / math.sqrt(2000), rel=0.02)


def test_a_diffusion_read_beside_a_heading_share_is_known_no_better_than_that_share():
    """Where the heading noise's share is most of the errors' growth (a fast swarm with a noisy heading), a
    share drawn 10 % under the recording's moves the diffusion far beyond the bootstrap's error: the error must
    count the heading noise's doubt (0.2 +- 0.01 rad/sqrt(s), its floor counted: the share +-16 %)."""
    assert heading_share_doubt(None) == 0.0
    assert heading_share_doubt((0.2, math.inf)) == 1.0
    doubt = heading_share_doubt((0.2, 0.01))
    assert doubt == pytest.approx(0.156, abs=0.001)
    rng = np.random.default_rng(0)
    windows, steps, period = 600, 20, 0.1
    k = np.tile(np.arange(1, steps + 1), windows)
    window = np.repeat(np.arange(windows), steps)
    share = 30.0 * (k * period) ** 3  # um^2: the heading noise's, drawn at the read noise
    x = np.column_stack([np.full(k.shape, 4.0), 2.0 * k * period, np.zeros(k.shape), np.zeros(k.shape)])
    mean = 4.0 + 2.0 * k * period + 1.1 * share  # 1 um of jitter, 1 um/sqrt(s) of diffusion
    growth = _Growth(x, mean * rng.chisquare(2, mean.shape) / 2, share, share, window // 40, window)
    q = _diffusion(growth, 0.0)
    assert abs(q - 1.0) > 4 * _diffusion_error(growth, 0.0, q)
    assert abs(q - 1.0) < _diffusion_error(replace(growth, known_doubt=doubt), 0.0, q)


@pytest.mark.timeout(300)
def test_a_base_that_over_states_the_heading_noise_and_slip_gets_the_swarms_in_the_twin(recoveries):
    """A base's heading noise and slip are a guess at the lab's ribbon; taken as known and too large, they made
    the twin noisier than the swarm (paper-rig variants 307 and 311: +47-56 % on the distance error). The fit
    reads both from the recording, whatever the base says: the heading noise from the detected axis, the slip's
    bound from the errors across it (the base that names a slip gives only its correlation time)."""
    plant, rec, r = recoveries[0]
    loud = replace(plant.model, heading_noise_rad_sqrt_s=0.3, slip_max_um_s=10.0)
    over = fit(rec.commands, rec.detections, FitOptions(base=loud))
    v, se = over.values, over.stderr
    truth = plant.model.heading_noise_rad_sqrt_s
    assert abs(v["heading_noise_rad_sqrt_s"] - truth) <= 3 * se["heading_noise_rad_sqrt_s"] + 0.01
    assert v["heading_noise_rad_sqrt_s"] == pytest.approx(r.values["heading_noise_rad_sqrt_s"], rel=0.05)
    assert v["slip_max_um_s"] <= 3 * se["slip_max_um_s"] and se["slip_max_um_s"] < 2.0  # the plant has none
    assert "slip_max_um_s" not in r.values  # a base without slip gets none
    assert abs(v["noise_um_sqrt_s"] - plant.model.noise_um_sqrt_s) <= 3 * se["noise_um_sqrt_s"]


@pytest.mark.timeout(300)
def test_the_slip_bound_is_read_from_the_errors_across_the_axis():
    """The paper rig's slip (10 um/s, correlation time 3 s) is a guess at the lab's ribbon. On the paper rig with
    half that slip, fitted on the nominal rig as its base, the bound read is the swarm's: the errors across the
    axis grow by the slip, those along it do not, and the isotropic diffusion is pinned along it."""
    _, params = base_simulator(load_raw(ROOT / "profiles/ab/paper-fig8-sm.toml")["nodes"])
    rig = swarm_model(params)
    rec = excite(Plant(replace(rig, slip_max_um_s=5.0), params.command_latency_s, 2.0), 11, RECORDING_S)
    r = fit(rec.commands, rec.detections, FitOptions(base=rig))
    slip, se = r.values["slip_max_um_s"], r.stderr["slip_max_um_s"]
    assert abs(slip - 5.0) <= 3 * se and se < 1.5, f"slip {slip:.2f} +- {se:.2f} um/s"


def test_a_heading_lag_at_its_bound_is_told():
    """Where the turn cap explains every turn (plant 6326), the heading lag goes to its bound and is not
    measured: the fit says so; with a measured lag it says nothing."""
    told = bound_notes({"max_turn_rate_rad_s": 0.35, "tau_heading_s": 0.02, "heading_noise_rad_sqrt_s": 0.32})
    assert len(told) == 1 and "heading lag reached its bound (0.02 s)" in told[0]
    assert bound_notes({"max_turn_rate_rad_s": 0.35, "tau_heading_s": 0.35, "heading_noise_rad_sqrt_s": 0.3}) == []
    assert "unlimited" in bound_notes({"max_turn_rate_rad_s": 6.0, "tau_heading_s": 0.4})[0]


def test_noisy_turns_are_told_with_the_latency_and_lag_they_leave_unsplit():
    """Where the heading noise turns the swarm about as far in a second as the turn cap turns it back (plant
    6582's fitted values), the fit says that the latency and the heading lag are not told apart; at 6627's
    (0.61 of the cap, recovered) and with an unlimited turn rate it says nothing."""
    told = noisy_turn_notes({"max_turn_rate_rad_s": 0.376, "heading_noise_rad_sqrt_s": 0.284,
                             "command_latency_s": 0.455, "tau_heading_s": 1.13})
    assert len(told) == 1 and "latency (0.46 s)" in told[0] and "heading lag (1.13 s)" in told[0]
    assert noisy_turn_notes({"max_turn_rate_rad_s": 0.467, "heading_noise_rad_sqrt_s": 0.285,
                             "command_latency_s": 0.09, "tau_heading_s": 0.55}) == []
    assert noisy_turn_notes({"max_turn_rate_rad_s": 6.0, "heading_noise_rad_sqrt_s": 4.3,
                             "command_latency_s": 0.09, "tau_heading_s": 0.55}) == []
    # the latency's error holds the noisy turns' share: 0.15 s there, a few ms on a typical plant
    corner = {"command_latency_s": 0.25, "heading_noise_rad_sqrt_s": 0.28, "max_turn_rate_rad_s": 0.36}
    typical = {**corner, "heading_noise_rad_sqrt_s": 0.15, "max_turn_rate_rad_s": 0.9}
    assert model_error_floor("command_latency_s", corner) > 0.14
    assert model_error_floor("command_latency_s", typical) < 0.02
    assert model_error_floor("command_latency_s", {**corner, "max_turn_rate_rad_s": 6.0}) < 0.02


def test_a_recording_shorter_than_the_identification_runs_is_told_so(recoveries):
    """The recovery's tolerances are stated for the identification profile's 300 s: a fit of a 150-s recording
    says so, with the field-on time it had; a 300-s one does not."""
    _, rec, r = recoveries[0]
    assert driven_s(rec.commands, rec.detections) == pytest.approx(RECORDING_S, abs=2.0)
    assert any(n.startswith(f"the field was on for {RECORDING_S:.0f} s") for n in r.notes)
    assert short_recording_notes(300.0, FitOptions()) == []


def _interval_errors(seed: int, dropped: float, slow_um: float, gaps: int = 3, n: int = 3000,
                     period: float = 0.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Errors of predictions from each detection to the ones 1..``gaps`` frames later (the model predicting
    only the start): 1 um of white jitter, 2 um/sqrt(s) of diffusion at 10 Hz and, as a mobility off the model
    makes it, an along-track speed error drifting over 20 s, ``slow_um`` um per frame; a share ``dropped`` of
    the frames not detected. Returns the errors (W, gaps, 2), where they are detected, and the start frames."""
    rng = np.random.default_rng(seed)
    total = n + gaps
    walk = np.cumsum(2.0 * np.sqrt(period) * rng.standard_normal((total, 2)), axis=0)
    a = np.exp(-period / 20.0)
    slow = np.zeros(total)
    for k in range(1, total):
        slow[k] = a * slow[k - 1] + np.sqrt(1 - a * a) * rng.standard_normal()
    heading = np.cumsum(0.05 * rng.standard_normal(total))
    along = np.column_stack([np.cos(heading), np.sin(heading)])
    x = walk + np.cumsum(slow_um * slow[:, None] * along, axis=0) + rng.standard_normal((total, 2))
    seen = rng.random(total) >= dropped
    starts = np.flatnonzero(seen[:n])
    later = starts[:, None] + np.arange(1, gaps + 1)
    return x[later] - x[starts][:, None], seen[later], starts


@pytest.mark.parametrize(("slow_um", "dropped", "within"), [(0.0, 0.0, 0.06), (1.0, 0.0, 0.06), (1.0, 0.6, 0.1)])
def test_the_jitter_is_read_beside_a_share_of_the_errors_that_drifts_over_seconds(slow_um, dropped, within):
    """The jitter must read within 6 % either way beside a drifting share of the errors (read from the pairs of
    consecutive frames alone, a 1-um drift, a share like plant 6273's, took it to 0.72 um), and within 10 %
    with 60 % of the frames dropped, on every one of 6 recordings: from consecutive frames alone, these read
    0.74 to 1.02 um."""
    for seed in range(6):
        d, ok, frame = _interval_errors(seed, dropped, slow_um)
        j, se = position_jitter(d, ok, frame)
        assert j == pytest.approx(1.0, rel=within), seed
        assert 0.005 < se < within, seed


def test_the_jitter_leaves_out_the_detections_after_a_flip_decided_near_its_threshold():
    """Plant 6326 (0.53 um of jitter beside 0.30 rad/sqrt(s) of heading noise and a 0.39 rad/s turn cap): its
    heading noise decides flips near their threshold at other moments than the model, whose speed, reversed
    through 0 by a flip, is then off for a few detections. With those detections, the jitter read at the true
    parameters was 14.5 % low, beyond the recovery's 12 %."""
    plant = draw_plant(6326)
    rec = excite(plant, 6326, RECORDING_S)
    opt = FitOptions()
    theta = model_theta(plant.model)
    jitter, se, _ = _jitter(theta, rec.commands, rec.detections, opt, plant.latency_s + 0.5 * opt.substep_s,
                            0.0, (1.0 - opt.holdout) * RECORDING_S)
    assert jitter == pytest.approx(plant.jitter_um, rel=0.12), (jitter, se)


@pytest.mark.timeout(300)
def test_a_large_mobility_std_is_not_taken_for_diffusion():
    """Plant 5013 (mobility std 0.18, diffusion 1.55 um/sqrt(s)): the growth regression's own speed-factor
    column took only part of the mobility's error, and the diffusion read 1.90 from 150 s; with the mobility
    the speed factors measure taken as known, it must land within 0.25 um/sqrt(s)."""
    plant = draw_plant(5013)
    rec = excite(plant, 5013, RECORDING_S)
    r = fit(rec.commands, rec.detections)
    true_q = plant.truth()["noise_um_sqrt_s"]
    assert r.values["noise_um_sqrt_s"] == pytest.approx(true_q, abs=0.25)
    assert r.values["mobility_std"] >= 0.08


@pytest.mark.timeout(300)
def test_the_mobility_drift_within_a_recording_is_not_read_as_diffusion():
    """Plant 2001 (diffusion 2.60 um/sqrt(s), mobility std 0.09, 5 minutes recorded): with one mobility std as
    every window's share, the recording's own drift of the mobility (its mean factor off 1, the factors of its
    fast windows off the rest) was partly read as diffusion, 3.32 um/sqrt(s); with the mobility's path taken as
    known and only the path's variance as the share, the diffusion must land within 0.5 of the truth."""
    plant = draw_plant(2001)
    rec = excite(plant, 2001, 300.0)
    r = fit(rec.commands, rec.detections)
    assert r.values["noise_um_sqrt_s"] == pytest.approx(plant.truth()["noise_um_sqrt_s"], abs=0.5)


@pytest.mark.timeout(300)
def test_a_drifting_mobility_is_not_read_as_the_speed_curve():
    """Plant 6048 (mobility std 0.16, correlation time 20 s, 150 s recorded): with one speed scale for the whole
    recording, the fit read the mobility's drift as the speed curve (exponent 1.42 for 1.16, v_max x mean
    mobility 18 % high); with the mobility's path smoothed from the windows' speed factors taken as known, both
    must land within the recovery tolerances."""
    plant = draw_plant(6048)
    rec = excite(plant, 6048, RECORDING_S)
    r = fit(rec.commands, rec.detections)
    errors = recovery(plant, rec, r)
    for name in ("speed_exponent (+-0.2)", "v_max x mean mobility (rel 12 %)"):
        err, limit = errors[name]
        assert err <= limit, f"{name}: error {err:.3g} > {limit:.3g}"


def test_the_speed_curves_mobility_share_is_the_spread_of_the_drift_a_fit_takes_along():
    """speed_curve_mobility_share: the variances of log v_max and of the exponent that an Ornstein-Uhlenbeck
    mobility lends a least-squares speed curve are those of the regression of drawn mobility paths onto the
    pitch regressors; the constant's is the recording's day (about var 2 tau / T over a long recording), and the
    exponent's grows when the pitches visited change as slowly as the mobility does (the 5-minute development
    plants' exponents were 2.4 of their printed errors off at the median without it, 1.1 with it), and when
    the fit's weights put it on fewer windows."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 240.0, 0.5)
    std, tau, draws = 0.15, 20.0, 3000
    a = np.exp(-0.5 / tau)
    z = np.empty((draws, len(t)))
    z[:, 0] = rng.standard_normal(draws)
    for i in range(1, len(t)):
        z[:, i] = a * z[:, i - 1] + np.sqrt(1 - a * a) * rng.standard_normal(draws)
    shares = {}
    for period_s in (100.0, 4.0):
        x = np.stack([np.ones(len(t)), -0.75 + 0.6 * np.sin(2 * np.pi * t / period_s)], axis=1)
        beta = np.linalg.lstsq(x, (std * z).T, rcond=None)[0]
        var_v, var_n = speed_curve_mobility_share(t, x, std ** 2, tau)
        assert var_v == pytest.approx(np.var(beta[0]), rel=0.12)
        assert var_n == pytest.approx(np.var(beta[1]), rel=0.12)
        shares[period_s] = var_n
    assert shares[100.0] > 5 * shares[4.0]
    # a fit on positions weighs the fast windows most: a steep speed curve's weights (the squared displacement,
    # pitch ratio ** 3) read its exponent from fewer windows, and its share is the weighted regression's, larger
    x = np.stack([np.ones(len(t)), -1.0 + 0.9 * np.sin(2 * np.pi * t / 4.0)], axis=1)
    w = np.exp(3.0 * x[:, 1])
    sw = np.sqrt(w)[:, None]
    beta = np.linalg.lstsq(x * sw, (std * z).T * sw, rcond=None)[0]
    var_v, var_n = speed_curve_mobility_share(t, x, std ** 2, tau, w)
    assert var_v == pytest.approx(np.var(beta[0]), rel=0.12)
    assert var_n == pytest.approx(np.var(beta[1]), rel=0.12)
    assert var_n > 1.5 * speed_curve_mobility_share(t, x, std ** 2, tau)[1]
    day, _ = speed_curve_mobility_share(t, np.stack([np.ones(len(t)), np.sin(t)], axis=1), std ** 2, tau)
    assert day == pytest.approx(std ** 2 * 2 * tau / 240.0, rel=0.25)
    assert speed_curve_mobility_share(t, x, 0.0, tau) == (0.0, 0.0)


def test_the_slips_share_of_the_motion_bias_is_the_spread_of_its_mean_as_the_windows_weigh_it():
    """slip_bias_share: a slip moves the swarm across its axis as a bias does at its speed, so the bias takes
    the slip's mean over the recording, each window weighed by its speed; its variance is that of drawn slips
    (tanh of an Ornstein-Uhlenbeck process), larger where the slip turns slowly, 0 without one. On the paper
    rig's slip alone (12 recordings) the bias spread by 0.09 over seeds, and its printed error with this share
    is 0.066 (the rendered rig's was 0.03 without it)."""
    rng = np.random.default_rng(12)
    t = np.arange(0.0, 225.0, 0.5)
    speed = 5.0 + 30.0 * np.abs(np.sin(t / 7.0))
    slip, draws = 10.0, 3000
    shares = {}
    for tau in (1.0, 3.0):
        a = np.exp(-0.5 / tau)
        z = np.empty((draws, len(t)))
        z[:, 0] = rng.standard_normal(draws)
        for i in range(1, len(t)):
            z[:, i] = a * z[:, i - 1] + np.sqrt(1 - a * a) * rng.standard_normal(draws)
        read = (slip * np.tanh(z)) @ speed / (speed @ speed)
        shares[tau] = slip_bias_share(t, speed, slip, tau)
        assert shares[tau] == pytest.approx(np.var(read), rel=0.12)
    assert shares[3.0] > 2 * shares[1.0]
    assert slip_bias_share(t, speed, 0.0, 3.0) == 0.0


@pytest.mark.timeout(300)
def test_the_latency_is_not_pulled_by_flips_decided_at_their_threshold():
    """Plant 6129 (latency 0.31 s, heading lag 0.74 s, turn cap 0.83 rad/s, 150 s recorded): a few windows in
    which the model reversed the rolling sense and the swarm, a few hundredths of a radian of heading away,
    turned instead, pulled the fitted latency to 0.15 s with the lags too long. Held in doubt, each such
    window taking the outcome its detections show, the latency and the heading lag must land near the truth."""
    plant = draw_plant(6129)
    rec = excite(plant, 6129, RECORDING_S)
    r = fit(rec.commands, rec.detections)
    assert r.values["command_latency_s"] == pytest.approx(plant.latency_s, abs=0.06)
    assert r.values["tau_heading_s"] == pytest.approx(plant.model.tau_heading_s, rel=0.15)


def test_the_mobility_path_follows_the_factors_as_far_as_their_noise_lets_it():
    """The smoother of the speed factors (mobility_path): an Ornstein-Uhlenbeck mobility measured with noise is
    recovered closer than the raw factors are, within the error its variance states; a mobility std of 0 gives
    1 everywhere."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 150.0, 0.5)
    a = np.exp(-0.5 / 20.0)
    z = np.empty(len(t))
    z[0] = rng.standard_normal()
    for i in range(1, len(t)):
        z[i] = a * z[i - 1] + np.sqrt(1 - a * a) * rng.standard_normal()
    truth = 1.0 + 0.15 * z
    # each factor's noise shared with its neighbours as overlapping 2-s windows share detections: a moving mean
    # of 4 white values 0.5 s apart has the correlation 1 - lag / 2 s the smoother assumes
    noise = np.convolve(rng.standard_normal(len(t) + 3), np.full(4, 0.5), mode="valid")
    factors = truth + 0.1 * noise
    path, var = mobility_path(t, factors, t, 0.15, 20.0, 0.01, 2.0)
    # (1 everywhere would be 0.15 off, the factors themselves 0.1; the smoother is some 0.056 off)
    off_truth = np.sqrt(np.mean((path - truth) ** 2))
    assert off_truth < 0.7 * np.sqrt(np.mean((factors - truth) ** 2))
    # its variance says how far off it is (the diffusion takes it as the mobility's share left), and is nil
    # with no mobility
    assert 0.5 < off_truth / np.sqrt(np.mean(var)) < 2.0, (off_truth, np.sqrt(np.mean(var)))
    flat, flat_var = mobility_path(t, factors, t, 0.0, 20.0, 0.01, 2.0)
    assert np.allclose(flat, 1.0) and np.allclose(flat_var, 0.0)
    # leaving out the factors within 2 s of each estimate is the smoother of the rest, evaluated there
    held, held_var = mobility_path(t, factors, t, 0.15, 20.0, 0.01, 2.0, leave_out_s=2.0)
    for k in (0, 100, len(t) - 1):
        rest = np.abs(t - t[k]) >= 2.0
        alone, alone_var = mobility_path(t[rest], factors[rest], t[k:k + 1], 0.15, 20.0, 0.01, 2.0)
        assert held[k] == pytest.approx(alone[0]) and held_var[k] == pytest.approx(alone_var[0])
    assert np.all(held_var > var)
    # a speed curve that is off adds a share that follows the pitch; where the pitches visited drift as slowly as
    # a mobility does, a smoother takes it for mobility. With the pitch and a constant as regressors it stays out
    # of the path, which then leaves the level to v_max (compared: the shapes)
    pitch = -0.75 + 0.75 * np.sin(2 * np.pi * t / 50.0)
    curve = np.stack([np.ones(len(t)), pitch], axis=1)
    off = factors + 0.1 * pitch
    shape = truth - truth.mean()
    rms = {}
    for k, x in (("with", curve), ("without", None)):
        path = mobility_path(t, off, t, 0.15, 20.0, 0.01, 2.0, x)[0]
        rms[k] = np.sqrt(np.mean((path - path.mean() - shape) ** 2))
    assert rms["with"] < 0.06 < rms["without"], rms


def test_too_little_excitation_is_refused_with_what_to_record():
    plant = draw_plant(5)
    rec = excite(plant, 5, 60.0)
    c = rec.commands
    flat = Commands(c.t_s, np.full_like(c.alpha_rad, 0.3), np.full_like(c.gamma_rad, 0.5), c.enabled)
    with pytest.raises(SwarmbusError, match="too little excitation.*direction.*pitch.*identify.toml"):
        fit(flat, rec.detections)


def _fit_cli(run: Path, out: Path, base: str = "profiles/ab/paper-fig8-sm.toml") -> subprocess.CompletedProcess:
    return subprocess.run([SWARMBUS, "fit", str(run), "--base", base, "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_fit_on_a_coil_rigs_recording_writes_a_twin_profile_that_extends_the_base(tmp_path, recoveries):
    plant, rec, _ = recoveries[0]
    run = tmp_path / "coil-rig.mcap"
    write_mcap(rec, run)  # command and swarm only: no truth, no frames, as from a coil rig
    out = tmp_path / "twin.toml"
    done = _fit_cli(run, out)
    assert done.returncode == 0, done.stderr
    assert "command_latency_s" in done.stdout and "held-out prediction RMS" in done.stdout
    twin = load_raw(out)
    params = twin["nodes"]["sim"]["params"]
    # the base's mobility map and ceiling slow the twin: its v_max is set so that its speed scale is the swarm's
    _, base = base_simulator(load_raw(ROOT / "profiles/ab/paper-fig8-sm.toml")["nodes"])
    twin_mean = whole_mobility_law(params["mobility_std"], swarm_model(base))[0]
    assert twin_mean < 0.95
    assert params["v_max_um_s"] * twin_mean == pytest.approx(
        plant.model.v_max_um_s * rec.fitted_mobility(), rel=0.15)
    assert "the base's mobility map (0.25) and its ceiling (1)" in out.read_text()
    # the base's heading noise (0.2 rad/sqrt(s)) is its guess: the twin has the swarm's
    assert params["heading_noise_rad_sqrt_s"] == pytest.approx(plant.model.heading_noise_rad_sqrt_s, rel=0.25)
    assert "heading_noise_rad_sqrt_s = " in out.read_text() and "slip_max_um_s = " in out.read_text()
    assert twin["nodes"]["controller"]["plugin"] == "sm"  # extends the base
    assert params["n_targets"] == 3  # the base's own simulator params stay


@pytest.mark.parametrize("topics, missing", [(("swarm",), "no 'command' topic"), (("command",), "no 'swarm' topic")])
def test_fit_refuses_a_recording_without_a_needed_topic(tmp_path, topics, missing):
    rec = excite(draw_plant(3), 3, 20.0)
    run = tmp_path / "partial.mcap"
    write_mcap(rec, run, topics)
    done = _fit_cli(run, tmp_path / "twin.toml")
    assert done.returncode == 2
    assert missing in done.stderr and "identify.toml" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "twin.toml").exists()


def test_fit_refuses_a_short_recording_with_a_clear_sentence(tmp_path):
    rec = excite(draw_plant(3), 3, 20.0)
    run = tmp_path / "short.mcap"
    write_mcap(rec, run)
    done = _fit_cli(run, tmp_path / "twin.toml")
    assert done.returncode == 2 and "too little excitation" in done.stderr and "Traceback" not in done.stderr
