"""The ribbon physics of the simulator (SwarmModel's head-tail symmetry, speed curve, step-out, bias, mobility
map, gradient pull, bend, length, end exchange, break-up) and how the camera renders the shape, seen through
the real blob detector on the rendered frames."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.simulator.physics import (
    Drive,
    RibbonShape,
    Setup,
    Simulation,
    SwarmModel,
    step_out_factor,
)
from swarmbus_plugins.simulator.render import Camera, RenderOptions, encode_frame, ribbon_centreline

from swarmbus.config.world import World
from swarmbus.contract.messages import Frame, Swarm
from swarmbus.contract.testing import make_plugin

QUIET = SwarmModel(noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0)
OPEN = World("open", (3000.0, 3000.0))


def open_sim(model: SwarmModel, seed: int = 0, heading: float = 0.0) -> Simulation:
    return Simulation(OPEN, model, Setup(start_um=(1500.0, 1500.0), start_heading_rad=heading, n_targets=0,
                                         physics_um_per_px=10.0), seed=seed)


def drive_for(sim: Simulation, alpha: float, gamma: float, seconds: float) -> None:
    sim.set_drive(Drive(alpha, gamma, True))
    sim.advance(sim.time_ns + int(round(seconds * 1e9)))


def test_a_symmetric_ribbon_reverses_instead_of_turning_half_way_round():
    sym = open_sim(replace(QUIET, max_turn_rate_rad_s=0.45))
    head = open_sim(replace(QUIET, max_turn_rate_rad_s=0.45, head_tail_symmetric=False))
    for sim in (sym, head):
        drive_for(sim, 0.0, 1.0, 3.0)  # rolling along +x
        drive_for(sim, math.pi, 1.0, 3.0)  # straight back
    # the symmetric ribbon rolls back along the same axis at once; the other one is still turning (0.45 rad/s)
    assert abs(math.remainder(sym.swarm.heading_rad - math.pi, 2 * math.pi)) < 1e-9
    assert sym.swarm.x_um < 1500.0 + 45 * 3.0 - 60.0
    assert abs(head.swarm.heading_rad) == pytest.approx(0.45 * 3.0, abs=1e-6)


def test_near_antiparallel_commands_do_not_flip_the_turn_of_a_turn_capped_swarm():
    # The stall: the command alternates just either side of the antiparallel direction (as noisy
    # feedback makes it); a body with a head flips its turn direction each time and keeps going the wrong
    # way for seconds, the symmetric ribbon reverses at once and follows the command.
    results = {}
    for sym in (True, False):
        sim = open_sim(replace(QUIET, max_turn_rate_rad_s=0.45, head_tail_symmetric=sym))
        drive_for(sim, 0.0, 1.0, 2.0)
        x0 = sim.swarm.x_um
        for k in range(8):
            drive_for(sim, math.pi + (0.15 if k % 2 else -0.15), 1.0, 0.5)
        results[sym] = x0 - sim.swarm.x_um  # progress along the command (-x) in 4 s
    assert results[True] > 0.8 * 45 * 4 - 45 * 0.5  # less the speed lag's reversal
    assert results[False] < 0  # still rolling away from where it is sent


def test_a_turn_below_a_right_angle_is_the_same_with_and_without_symmetry():
    a, b = open_sim(QUIET), open_sim(replace(QUIET, head_tail_symmetric=False))
    for sim in (a, b):
        drive_for(sim, 1.2, 0.8, 4.0)
    assert (a.swarm.x_um, a.swarm.y_um, a.swarm.heading_rad) == (b.swarm.x_um, b.swarm.y_um, b.swarm.heading_rad)


def test_speed_curve_exponent_and_step_out():
    m = replace(QUIET, speed_exponent=2.0)
    assert m.commanded_speed(0.5)[0] == pytest.approx(45.0 * 0.25)
    assert m.commanded_speed(-1.0)[0] == pytest.approx(-45.0)
    assert step_out_factor(10.0, 0.0) == 1.0 and step_out_factor(8.0, 10.0) == 1.0
    assert step_out_factor(20.0, 10.0) == pytest.approx((20 - math.sqrt(300)) / 20)
    slow = replace(QUIET, field_hz=20.0, step_out_hz=10.0)
    assert slow.commanded_speed(1.0)[0] == pytest.approx(45.0 * step_out_factor(20.0, 10.0))


def test_motion_bias_turns_the_motion_off_the_field_direction():
    sim = open_sim(replace(QUIET, motion_bias_rad=0.2))
    drive_for(sim, 0.0, 1.0, 10.0)
    assert sim.swarm.heading_rad == pytest.approx(0.0, abs=1e-6)  # the axis follows the field
    assert math.atan2(sim.swarm.y_um - 1500, sim.swarm.x_um - 1500) == pytest.approx(0.2, abs=0.01)


def test_mobility_map_is_smooth_seeded_and_of_its_std():
    model = replace(QUIET, mobility_patch_std=0.3, mobility_patch_um=600.0)
    maps = [open_sim(model, seed).mobility_map for seed in range(40)]
    samples = np.array([[m(x, y) for x in np.linspace(0, 3000, 12) for y in np.linspace(0, 3000, 12)] for m in maps])
    assert samples.std() == pytest.approx(0.3, rel=0.25) and samples.mean() == pytest.approx(1.0, abs=0.05)
    m = maps[0]
    assert abs(m(1000.0, 1000.0) - m(1010.0, 1000.0)) < 0.05  # smooth on the scale of a step
    assert open_sim(model, 3).mobility_map(700.0, 900.0) == open_sim(model, 3).mobility_map(700.0, 900.0)
    sim = open_sim(model, 0)
    drive_for(sim, 0.0, 1.0, 3.0)
    assert sim.swarm.speed_um_s == pytest.approx(45.0 * m(sim.swarm.x_um, sim.swarm.y_um), rel=0.05)


def test_gradient_pull_moves_a_swarm_with_the_field_off():
    sim = open_sim(replace(QUIET, gradient_pull_um_s=2.0, gradient_toward_um=(2500.0, 1500.0),
                           gradient_reach_um=500.0))
    sim.advance(10**10)  # 10 s, field off
    assert sim.swarm.x_um == pytest.approx(1520.0, abs=0.1) and sim.swarm.y_um == pytest.approx(1500.0)


def test_the_ribbon_bends_into_its_turn_and_straightens_on_a_straight():
    sim = open_sim(QUIET)
    drive_for(sim, 0.0, 1.0, 3.0)
    assert sim.swarm.curvature_per_um == 0.0
    drive_for(sim, 0.8, 1.0, 0.3)  # turning left
    assert sim.swarm.curvature_per_um > 0
    assert sim.swarm.curvature_per_um <= 1.5 / QUIET.length_um
    drive_for(sim, -0.8, 1.0, 0.6)
    assert sim.swarm.curvature_per_um < 0
    drive_for(sim, -0.8, 1.0, 10.0)
    assert abs(sim.swarm.curvature_per_um) < 1e-5
    assert open_sim(replace(QUIET, bend_follow=0.0)).shape.curvature_per_um == 0.0


def test_a_reversal_of_the_rolling_sense_keeps_the_bent_ribbon_where_it_lies():
    # A flip reads the same ribbon's axis the other way (heading + pi): its bend, measured to the left of the
    # heading, changes sign, so the centre line the camera sees does not jump to the other side of the path.
    sim = open_sim(replace(QUIET, max_turn_rate_rad_s=0.45))
    drive_for(sim, 0.0, 1.0, 3.0)
    drive_for(sim, 0.8, 1.0, 0.3)  # turning left: bent
    assert sim.swarm.curvature_per_um > 0

    def seen() -> np.ndarray:
        s = sim.swarm
        pose = Swarm(stamp_ns=0, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad, length_um=QUIET.length_um)
        return ribbon_centreline(pose, sim.shape, 200).mean(axis=0)

    before = seen()
    heading = sim.swarm.heading_rad
    drive_for(sim, 0.8 + math.pi, 1.0, 0.02)  # straight back: the ribbon reverses its rolling sense
    assert abs(math.remainder(sim.swarm.heading_rad - heading - math.pi, 2 * math.pi)) < 0.05
    assert sim.swarm.curvature_per_um < 0
    after = seen()
    assert np.hypot(*(after - before)) < 2.0  # it moved ~1 um in 0.02 s; a jump would be 2 x ~10 um


def test_a_reversal_of_the_rolling_sense_keeps_the_ribbons_ends_where_they_are():
    # The end exchange shifts the visible ribbon toward its heading; a flip turns the heading round, so the
    # shift changes sign with it and the picture does not jump by twice the shift (it did, at every flip: the
    # paper rig's rendered identification run has 35 flips in 300 s, with jumps of 11 um at the median).
    sim = open_sim(replace(QUIET, bend_follow=0.0, end_exchange_um=8.0, end_tau_s=1000.0))
    drive_for(sim, 0.0, 1.0, 3.0)
    sim.swarm.end_z = 1.5  # a 12 um shift

    def seen() -> np.ndarray:
        s = sim.swarm
        pose = Swarm(stamp_ns=0, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad, length_um=sim.length_um)
        return ribbon_centreline(pose, sim.shape, 200).mean(axis=0)

    before = seen()
    drive_for(sim, math.pi, 1.0, 0.02)
    assert abs(math.remainder(sim.swarm.heading_rad - math.pi, 2 * math.pi)) < 0.05  # it reversed
    assert np.hypot(*(seen() - before)) < 2.0


def test_length_fluctuates_with_its_std_and_stretches_with_the_pitch():
    model = replace(QUIET, length_std=0.05, length_tau_s=5.0)
    lengths = []
    for seed in range(4):
        sim = open_sim(model, seed)
        for _ in range(100):
            drive_for(sim, 0.0, 0.5, 1.0)
            lengths.append(sim.length_um)
    assert np.std(lengths) / 200.0 == pytest.approx(0.05, rel=0.35)
    stretch = replace(QUIET, length_pitch_gain=0.2)
    sim = open_sim(stretch)
    drive_for(sim, 0.0, 1.0, 0.1)
    assert sim.length_um == pytest.approx(200.0 * 1.1)
    drive_for(sim, 0.0, 0.0, 0.1)
    assert sim.length_um == pytest.approx(200.0 * 0.9)


def test_end_exchange_shifts_the_visible_ribbon_and_sheds_clumps():
    model = replace(QUIET, end_exchange_um=15.0, end_tau_s=1.0)
    shifts, loose = [], []
    sim = open_sim(model, 2)
    for _ in range(400):
        drive_for(sim, 0.0, 0.5, 0.5)
        shifts.append(sim.shape.end_shift_um)
        loose.append(sim.shape.loose)
    assert np.std(shifts) == pytest.approx(15.0, rel=0.3)
    assert max(loose) >= 1 and min(loose) == 0


def test_break_up_past_gamma_m():
    assert QUIET.fragments(0.9) == 1 and QUIET.fragments(1.15) == 2 and QUIET.fragments(3.0) == 4
    assert replace(QUIET, break_up=False).fragments(3.0) == 1


def _detect(swarm: Swarm, shape: RibbonShape | None, noise_std: float = 0.0) -> Swarm:
    cam = Camera(OPEN, RenderOptions(noise_std=noise_std), seed=1)
    plugin, node = make_plugin(BlobDetector, world=OPEN)
    plugin.on_message("frame", Frame.from_bytes(0, encode_frame(cam.render(swarm, [], shape)), "jpeg"))
    return node.last("swarm")


def test_a_straight_whole_shape_renders_exactly_the_stadium():
    cam = Camera(OPEN, RenderOptions(), seed=1)
    pose = Swarm(stamp_ns=0, x_um=1400.0, y_um=1600.0, heading_rad=0.4, length_um=200.0)
    a = cam.render(pose, [], RibbonShape())
    cam2 = Camera(OPEN, RenderOptions(), seed=1)
    assert np.array_equal(a, cam2.render(pose, []))


def test_the_detected_centre_moves_into_the_bend_and_along_the_end_shift():
    pose = Swarm(stamp_ns=0, x_um=1500.0, y_um=1500.0, heading_rad=0.0, length_um=200.0)
    straight = _detect(pose, None)
    bent = _detect(pose, RibbonShape(curvature_per_um=1.0 / 150.0))
    shifted = _detect(pose, RibbonShape(end_shift_um=20.0))
    # an arc of 200 um on a 150 um radius: its centre line's centroid lies 11 um toward the centre of the turn;
    # the detector (second moments of the thresholded blob, ends from the profile) sees most of that
    centroid = ribbon_centreline(pose, RibbonShape(curvature_per_um=1.0 / 150.0), 400).mean(axis=0)
    assert abs(straight.y_um - 1500.0) < 2.0
    assert centroid[1] - 1500.0 > 10.0
    assert 0.4 * (centroid[1] - 1500.0) < bent.y_um - 1500.0 < centroid[1] - 1500.0 + 3.0
    assert shifted.x_um - straight.x_um == pytest.approx(20.0, abs=4.0)
    assert shifted.length_um == pytest.approx(straight.length_um, abs=6.0)


def test_a_broken_ribbon_is_seen_as_a_smaller_piece_with_less_confidence():
    pose = Swarm(stamp_ns=0, x_um=1500.0, y_um=1500.0, heading_rad=0.0, length_um=200.0)
    whole = _detect(pose, None, noise_std=2.0)
    broken = _detect(pose, RibbonShape(fragments=3), noise_std=2.0)
    assert broken.confidence < whole.confidence
