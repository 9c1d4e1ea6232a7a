"""Physical invariants of the virtual rig: walls hold, bounces keep speed, tracking stops targets, seeds repeat."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.simulator.physics import (
    Drive,
    Setup,
    Simulation,
    SwarmModel,
    SwarmState,
    TargetState,
    Walls,
    step_swarm,
    step_target,
    track,
)

from swarmbus.config.registry import registry
from swarmbus.config.world import World, rect

PX = 2.0  # physics raster scale of the default Setup
commands = st.lists(st.tuples(st.floats(-math.pi, math.pi), st.floats(-1.6, 1.6), st.booleans(),
                              st.integers(1, 80)), min_size=1, max_size=12)


def world(name: str) -> World:
    return registry().worlds[name]()


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(["maze-default", "maze-hard", "maze-easy"]), cmds=commands,
       seed=st.integers(0, 2**16), fast=st.booleans(), start=st.tuples(st.floats(0, 3000), st.floats(0, 3000)))
def test_no_command_sequence_moves_the_swarm_through_a_wall(name, cmds, seed, fast, start):
    """Whatever the commands, noise and speed, the swarm centre keeps its contact radius from every wall."""
    w = world(name)
    model = SwarmModel(v_max_um_s=400.0 if fast else 45.0, noise_um_sqrt_s=40.0 if fast else 2.0,
                       drift_um_s=(30.0, -20.0) if fast else (0.0, 0.0))
    sim = Simulation(w, model, Setup(start_um=start, n_targets=0), seed=seed)
    r = model.contact_radius_um
    for alpha, gamma, enabled, steps in cmds:
        sim.set_drive(Drive(alpha, gamma, enabled))
        for _ in range(steps):
            sim.step()
            d = float(w.distance_to_walls_um(np.array([sim.swarm.x_um, sim.swarm.y_um])))
            assert d >= r - 1.5 * PX, (d, sim.swarm)


def test_swarm_driven_into_a_wall_stops_slides_and_counts_one_collision():
    w = World("wall", (2000.0, 2000.0), (rect(1000, 0, 1100, 2000),))
    sim = Simulation(w, SwarmModel(noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0),
                     Setup(start_um=(700.0, 1000.0), n_targets=0))
    sim.set_drive(Drive(math.radians(30), 1.0, True))  # into the wall at 30 degrees: it slides upward
    sim.advance(20 * 10**9)
    s = sim.swarm
    assert 1000 - 100 - 1.5 * PX <= s.x_um <= 900.0
    assert 1000 + 200 < s.y_um < 1900 - 100  # slid along the wall
    assert s.collisions == 1 and s.in_contact
    sim.set_drive(Drive(math.pi, 1.0, True))  # away, then back again: a second collision
    sim.advance(sim.time_ns + 5 * 10**9)
    assert not sim.swarm.in_contact
    sim.set_drive(Drive(0.0, 1.0, True))
    sim.advance(sim.time_ns + 20 * 10**9)
    assert sim.swarm.collisions == 2


def test_speed_follows_pitch_up_to_gamma_m_and_degrades_past_it():
    m = SwarmModel()
    assert m.commanded_speed(0.0) == (0.0, 1.0)
    assert m.commanded_speed(0.5)[0] == pytest.approx(22.5)
    assert m.commanded_speed(1.0) == (pytest.approx(45.0), 1.0)
    v, noise = m.commanded_speed(1.3)
    assert v < 45.0 * 0.3 and noise > 2.0
    assert m.commanded_speed(-0.5)[0] == pytest.approx(-22.5)
    # the first-order lag: after tau the speed has covered 1 - 1/e of the step
    s = SwarmState(1500.0, 1500.0)
    walls = Walls(world("open"), PX)
    for _ in range(50):
        step_swarm(s, Drive(0.0, 1.0, True), replace(m, noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0),
                   walls, 0.01, (0.0, 0.0, 0.0))
    assert s.speed_um_s == pytest.approx(45.0 * (1 - math.exp(-1.0)), rel=1e-6)


def test_field_off_keeps_the_swarm_in_place_up_to_drift():
    w = world("open")
    sim = Simulation(w, SwarmModel(), Setup(n_targets=0), seed=1)
    sim.advance(10 * 10**9)
    assert (sim.swarm.x_um, sim.swarm.y_um) == (1500.0, 1500.0)
    sim = Simulation(w, SwarmModel(drift_um_s=(3.0, 0.0)), Setup(n_targets=0), seed=1)
    sim.advance(10 * 10**9)
    assert sim.swarm.x_um == pytest.approx(1530.0) and sim.swarm.y_um == pytest.approx(1500.0)


@settings(max_examples=15, deadline=None)
@given(name=st.sampled_from(["maze-default", "maze-hard", "maze-easy", "open"]), seed=st.integers(0, 2**16))
def test_a_bounce_keeps_the_target_speed(name, seed):
    w = world(name)
    sim = Simulation(w, setup=Setup(n_targets=3), seed=seed)
    walls = sim.walls
    turns = 0
    for k in range(30000):  # up to 300 s, 4800 um: longer than any straight line in a 3000 um arena
        before = [(t.vx_um_s, t.vy_um_s) for t in sim.targets]
        for t in sim.targets:
            step_target(t, walls, 0.01)
        for t, (vx, vy) in zip(sim.targets, before, strict=True):
            assert abs(math.hypot(t.vx_um_s, t.vy_um_s) - 16.0) < 1e-9
            turns += (t.vx_um_s, t.vy_um_s) != (vx, vy)
        if k % 20 == 0:
            pts = np.array([(t.x_um, t.y_um) for t in sim.targets])
            assert np.all(w.distance_to_walls_um(pts) >= 104.0 - 1.5 * PX)
        if turns >= 3:
            break
    assert turns >= 1


def test_bounce_is_specular_off_a_flat_wall():
    w = World("wall", (2000.0, 2000.0), (rect(1000, 0, 1100, 2000),))
    t = TargetState(0, 800.0, 1000.0, 16.0 * math.cos(0.5), 16.0 * math.sin(0.5), 104.0)
    walls = Walls(w, PX)
    for _ in range(3000):
        step_target(t, walls, 0.01)
    assert t.vx_um_s == pytest.approx(-16.0 * math.cos(0.5), abs=1e-9)
    assert t.vy_um_s == pytest.approx(16.0 * math.sin(0.5), abs=1e-9)


@given(dx=st.floats(-300, 300), dy=st.floats(-300, 300))
def test_tracking_deactivates_and_stops_a_target(dx, dy):
    swarm = SwarmState(1000.0, 1000.0)
    t = TargetState(7, 1000.0 + dx, 1000.0 + dy, 10.0, -5.0, 104.0)
    hit = track(swarm, [t], 123)
    inside = math.hypot(dx, dy) <= 104.0
    assert (hit == [t]) == inside
    assert t.active is not inside
    if inside:
        assert (t.vx_um_s, t.vy_um_s, t.tracked_ns) == (0.0, 0.0, 123)
        x, y = t.x_um, t.y_um
        step_target(t, Walls(world("open"), PX), 0.01)
        assert (t.x_um, t.y_um) == (x, y)


def test_swarm_driven_at_a_target_tracks_it_and_it_stays():
    w = world("open")
    sim = Simulation(w, setup=Setup(n_targets=1, target_speed_um_s=0.0), seed=4)
    t = sim.targets[0]
    sim.set_drive(Drive(math.atan2(t.y_um - sim.swarm.y_um, t.x_um - sim.swarm.x_um), 1.0, True))
    hit = sim.advance(120 * 10**9)
    assert hit == [t] and not t.active and sim.done
    pos = (t.x_um, t.y_um)
    sim.advance(sim.time_ns + 10**9)
    assert (t.x_um, t.y_um) == pos


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31), cmds=commands)
def test_the_same_seed_gives_the_same_trajectory(seed, cmds):
    def run(s: int) -> list[tuple[float, ...]]:
        sim = Simulation(world("maze-default"), seed=s)
        out = [tuple((t.x_um, t.y_um) for t in sim.targets)]
        for alpha, gamma, enabled, steps in cmds:
            sim.set_drive(Drive(alpha, gamma, enabled))
            for _ in range(steps):
                sim.step()
                out.append((sim.swarm.x_um, sim.swarm.y_um, sim.swarm.heading_rad,
                            *(c for t in sim.targets for c in (t.x_um, t.y_um, t.vx_um_s))))
        return out

    assert run(seed) == run(seed)
    assert run(seed)[0] != run(seed + 1)[0]  # the targets start elsewhere


def test_random_target_starts_are_free_apart_and_away_from_the_swarm():
    w = world("maze-hard")
    for seed in range(5):
        sim = Simulation(w, seed=seed)
        pts = np.array([(t.x_um, t.y_um) for t in sim.targets])
        assert len(pts) == 3
        assert np.all(w.distance_to_walls_um(pts) >= 104.0)
        assert np.all(np.hypot(pts[:, 0] - sim.swarm.x_um, pts[:, 1] - sim.swarm.y_um) >= 600.0)
        d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
        assert np.all(d[~np.eye(3, dtype=bool)] >= 208.0)
        assert all(math.hypot(t.vx_um_s, t.vy_um_s) == pytest.approx(16.0) for t in sim.targets)


def test_a_start_inside_a_wall_moves_to_the_nearest_free_place():
    w = World("wall", (2000.0, 2000.0), (rect(1000, 0, 1100, 2000),))
    sim = Simulation(w, setup=Setup(start_um=(1050.0, 1000.0), n_targets=0))
    assert w.distance_to_walls_um(np.array([sim.swarm.x_um, sim.swarm.y_um])) >= 100.0 - 1.5 * PX
    assert abs(sim.swarm.y_um - 1000.0) < 5.0


# Plant effects that are off by default (SwarmModel.max_turn_rate_rad_s, turn_deadband_rad, mobility_std,
# slip_max_um_s): each does what it says, the defaults leave the physics exactly as it was, seeds repeat.

QUIET = SwarmModel(noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0)


OPEN = World("open", (3000.0, 3000.0))


def open_sim(model: SwarmModel, seed: int = 0) -> Simulation:
    return Simulation(OPEN, model, Setup(start_um=(1500.0, 1500.0), n_targets=0, physics_um_per_px=10.0),
                      seed=seed)


def drive_for(sim: Simulation, alpha: float, gamma: float, seconds: float) -> None:
    sim.set_drive(Drive(alpha, gamma, True))
    sim.advance(sim.time_ns + int(seconds * 1e9))


def test_the_new_effects_are_off_by_default_and_leave_the_trajectory_as_it_was():
    # Recorded with the physics before these effects existed (same model, setup, seed and drives). The
    # head-tail symmetry (on by default since, as every ribbon has it) is switched off here: the second drive
    # is 1.7 rad off the heading, which a symmetric ribbon answers by reversing its rolling sense.
    sim = Simulation(World("open", (3000.0, 3000.0)),
                     SwarmModel(drift_um_s=(3.0, -2.0), swirl_um_s=4.0, head_tail_symmetric=False),
                     Setup(start_um=(1500.0, 1500.0), n_targets=2), seed=7)
    assert not sim.model.varies and sim.model.max_turn_rate_rad_s == 0 and sim.model.turn_deadband_rad == 0
    for alpha, gamma, n in [(0.3, 0.8, 150), (2.0, 1.2, 100), (-1.0, 0.5, 120)]:
        sim.set_drive(Drive(alpha, gamma, True))
        for _ in range(n):
            sim.step()
    got = (sim.swarm.x_um, sim.swarm.y_um, sim.swarm.heading_rad, sim.targets[0].x_um)
    assert got == pytest.approx((1577.7260743470715, 1516.3295500405275, -0.917997098918736, 2103.0636910195644),
                                abs=1e-9)


def test_turn_rate_limit_bounds_the_reorientation_but_not_small_turns():
    limited = open_sim(replace(QUIET, max_turn_rate_rad_s=0.5))
    free = open_sim(QUIET)
    for sim in (limited, free):
        drive_for(sim, math.pi / 2, 0.5, 1.0)
    assert limited.swarm.heading_rad == pytest.approx(0.5, abs=1e-9)  # 1 s at 0.5 rad/s
    assert free.swarm.heading_rad > 1.0  # the lag alone turns much faster
    small_l, small_f = open_sim(replace(QUIET, max_turn_rate_rad_s=0.5)), open_sim(QUIET)
    for sim in (small_l, small_f):
        drive_for(sim, 0.05, 0.5, 2.0)  # a small turn never asks for more than 0.05 / 0.3 rad/s
    assert small_l.swarm.heading_rad == small_f.swarm.heading_rad


def test_turn_deadband_holds_the_heading_and_turns_short_by_it():
    model = replace(QUIET, turn_deadband_rad=0.1)
    sim = open_sim(model)
    drive_for(sim, 0.08, 0.5, 5.0)
    assert sim.swarm.heading_rad == 0.0
    drive_for(sim, 0.6, 0.5, 5.0)
    assert sim.swarm.heading_rad == pytest.approx(0.5, abs=1e-3)
    drive_for(sim, 0.45, 0.5, 5.0)  # back within the band of the new heading: stays
    assert sim.swarm.heading_rad == pytest.approx(0.5, abs=1e-3)


def test_mobility_factor_differs_per_seed_varies_in_time_and_scales_the_speed():
    model = replace(QUIET, mobility_std=0.3, mobility_tau_s=20.0)
    starts = [model.mobility(open_sim(model, seed).swarm.mobility_z) for seed in range(200)]
    assert np.std(starts) == pytest.approx(0.3, rel=0.2) and np.mean(starts) == pytest.approx(1.0, abs=0.06)
    sim = open_sim(model, seed=3)
    factors = []
    for _ in range(200):
        drive_for(sim, 0.0, 1.0, 1.0)
        factors.append(model.mobility(sim.swarm.mobility_z))
    assert 0.1 <= min(factors) < max(factors)
    lags = np.corrcoef(factors[:-1], factors[1:])[0, 1]
    assert lags > 0.8  # slowly varying: 1 s steps of a 20 s process (exp(-1/20) = 0.95)
    one = open_sim(model, seed=5)
    drive_for(one, 0.0, 1.0, 0.01)  # one substep, driven with the factor it ends with
    f1 = model.mobility(one.swarm.mobility_z)
    assert one.swarm.speed_um_s == pytest.approx(model.v_max_um_s * f1 * (1 - math.exp(-0.01 / 0.5)), rel=1e-9)


def test_slip_is_lateral_bounded_and_only_with_the_field_on():
    model = replace(QUIET, slip_max_um_s=10.0, slip_tau_s=1.0)
    for seed in range(5):
        sim = open_sim(model, seed)
        drive_for(sim, 0.0, 0.0, 20.0)  # field on, no pitch: only the slip moves the swarm, across the heading
        assert sim.swarm.x_um == pytest.approx(1500.0, abs=1e-9)
        assert 0 < abs(sim.swarm.y_um - 1500.0) <= 10.0 * 20.0
    off = open_sim(model)
    off.advance(10**10)
    assert (off.swarm.x_um, off.swarm.y_um) == (1500.0, 1500.0)


@pytest.mark.parametrize("effects", [dict(mobility_std=0.3), dict(slip_max_um_s=8.0),
                                     dict(max_turn_rate_rad_s=0.5, turn_deadband_rad=0.05)])
def test_the_effects_repeat_per_seed(effects):
    def run(seed: int) -> list[tuple[float, float, float]]:
        sim = open_sim(replace(SwarmModel(), **effects), seed)
        out = []
        for alpha in (0.0, 1.5, -2.5, 0.7):
            drive_for(sim, alpha, 0.8, 3.0)
            out.append((sim.swarm.x_um, sim.swarm.y_um, sim.swarm.heading_rad))
        return out

    assert run(11) == run(11)
    assert run(11) != run(12)


def test_mobility_ceiling_caps_the_speed_at_v_max_but_not_a_slow_patch():
    fast = replace(QUIET, mobility_std=0.5)  # the time process only: the same per seed wherever the swarm is
    capped = replace(fast, mobility_ceiling=1.0)
    peaks, lows = [], []
    for seed in range(6):
        free, cap = open_sim(fast, seed), open_sim(capped, seed)
        for _ in range(40):
            for sim in (free, cap):
                drive_for(sim, 0.0, 1.0, 1.0)
            peaks.append((free.swarm.speed_um_s, cap.swarm.speed_um_s))
    free_max = max(p[0] for p in peaks)
    assert free_max > 1.2 * QUIET.v_max_um_s  # uncapped, a good patch on a good day runs faster than v_max
    assert max(p[1] for p in peaks) <= QUIET.v_max_um_s + 1e-9
    lows = [p for p in peaks if p[0] < 0.7 * QUIET.v_max_um_s]
    # below the ceiling: unchanged (up to the speed lag's memory of a factor above it a moment ago)
    assert lows and all(c == pytest.approx(f, rel=0.01) for f, c in lows)


def test_a_misaligned_ribbon_slows_by_the_projection_of_the_rolling():
    model = replace(QUIET, alignment_speed_loss=1.0, tau_heading_s=1e6)  # the heading stays put
    sim, ref = open_sim(model), open_sim(replace(model, alignment_speed_loss=0.0))
    for s in (sim, ref):
        drive_for(s, math.pi / 3, 1.0, 10.0)  # 60 degrees off the axis: half the speed
    assert sim.swarm.speed_um_s == pytest.approx(0.5 * ref.swarm.speed_um_s, rel=1e-3)
    half = open_sim(replace(model, alignment_speed_loss=0.5))
    drive_for(half, math.pi / 2, 1.0, 10.0)  # a right angle: loses half its speed with a loss of 0.5
    assert half.swarm.speed_um_s == pytest.approx(0.5 * ref.swarm.speed_um_s, rel=1e-3)
    aligned = open_sim(replace(QUIET, alignment_speed_loss=1.0))
    drive_for(aligned, 0.0, 1.0, 10.0)
    assert aligned.swarm.speed_um_s == pytest.approx(ref.swarm.speed_um_s, rel=1e-6)
