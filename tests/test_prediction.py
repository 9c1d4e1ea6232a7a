"""Target prediction with bounces and the constant-velocity Kalman tracker, against the simulator's physics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from swarmbus_plugins.detectors.tracking import TargetTracker
from swarmbus_plugins.prediction import Arena, cv_init, cv_predict, cv_reflect, predict, trajectory
from swarmbus_plugins.simulator.physics import Setup, Simulation, TargetState, step_target

from swarmbus.config.world import World, rect
from swarmbus.config.world_source import open_world


def box(size: float = 1000.0) -> World:
    return World("box", (size, size))


def test_a_straight_flight_is_exact_and_a_border_reflects_it_specularly() -> None:
    arena = Arena(box())
    x, y, vx, vy = predict(arena, 500.0, 500.0, 10.0, 0.0, 100.0, 20.0)
    assert (x, y, vx, vy) == pytest.approx((700.0, 500.0, 10.0, 0.0), abs=1e-6)
    # 40 s at 10 um/s: 400 um to the right reaches x = 900 (the rim touches the border) after 40 s... the
    # centre turns at x = 900 - eps after 40 s and comes back 200 um in the last 20 s of 60 s.
    x, y, vx, vy = predict(arena, 500.0, 500.0, 10.0, 0.0, 100.0, 60.0)
    assert vx == pytest.approx(-10.0) and vy == pytest.approx(0.0, abs=1e-9)
    assert x == pytest.approx(700.0, abs=3.0) and y == pytest.approx(500.0, abs=1e-6)
    # An oblique bounce keeps the tangential component and the speed.
    x, y, vx, vy = predict(arena, 500.0, 500.0, 12.0, 5.0, 100.0, 60.0)
    assert (vx, vy) == pytest.approx((-12.0, 5.0), abs=0.2)
    assert math.hypot(vx, vy) == pytest.approx(13.0, rel=1e-9)


def test_a_stopped_target_stays_and_a_target_in_a_wall_pocket_reverses() -> None:
    arena = Arena(box())
    assert predict(arena, 300.0, 300.0, 0.0, 0.0, 100.0, 100.0)[:2] == (300.0, 300.0)
    traj = trajectory(arena, 500.0, 500.0, 10.0, 0.0, 100.0, 200.0)
    assert traj.bounces >= 2 and all(abs(np.linalg.det(m)) == pytest.approx(1.0) for m in traj.reflections)


@pytest.mark.parametrize("world_name", ["maze-default", "maze-hard"])
def test_prediction_matches_the_simulator_over_5_and_20_s(world_name: str) -> None:
    """Fresh target states from the simulator's seeded generator (seeds 0-5): predicted from the true state,
    the position 5 s and 20 s later agrees with the simulator's substep physics."""
    world = open_world(world_name)
    arena = Arena(world)
    errors: dict[int, list[float]] = {5: [], 20: []}
    for seed in range(6):
        sim = Simulation(world, setup=Setup(n_targets=3), seed=seed)
        for t in sim.targets:
            st = TargetState(t.id, t.x_um, t.y_um, t.vx_um_s, t.vy_um_s, t.radius_um)
            for _ in range(3):
                traj = trajectory(arena, st.x_um, st.y_um, st.vx_um_s, st.vy_um_s, st.radius_um, 20.0)
                for step in range(1, 2001):
                    step_target(st, sim.walls, 0.01)
                    if step in (500, 2000):
                        (px, py), = traj.at(step / 100)
                        errors[step // 100].append(math.hypot(px - st.x_um, py - st.y_um))
    for h, e in errors.items():
        # Most predictions are exact to a fraction of a micrometre; a rare corner bounce may differ.
        assert np.percentile(e, 90) < 1.0, (h, np.percentile(e, 90))
        assert np.median(e) < 0.2


def test_the_kalman_tracker_estimates_velocity_through_a_bounce() -> None:
    world = World("corridor", (2000.0, 1000.0), (rect(0.0, 0.0, 2000.0, 200.0),))
    arena = Arena(world)
    tracker = TargetTracker(arena=arena, meas_std_um=2.0)
    rng = np.random.default_rng(7)
    st = TargetState(0, 1000.0, 600.0, 9.0, -14.0, 104.0)
    walls = Simulation(world, setup=Setup(n_targets=0)).walls
    bounced_at = None
    errors = []
    for frame in range(400):  # 40 s at 10 fps
        for _ in range(10):
            vy_before = st.vy_um_s
            step_target(st, walls, 0.01)
            if bounced_at is None and vy_before < 0 < st.vy_um_s:
                bounced_at = frame
        z = (st.x_um + rng.normal(0, 2.0), st.y_um + rng.normal(0, 2.0))
        (track,) = tracker.update([(z[0], z[1], 104.0, True)], frame * 100_000_000)
        errors.append(math.hypot(track.vx_um_s - st.vx_um_s, track.vy_um_s - st.vy_um_s))
    assert bounced_at is not None and 30 < bounced_at < 390
    # After 3 s the estimate has settled, and it stays right through the bounce: only within a frame of the
    # bounce (the estimate one frame early or late) does it differ by the reflected component.
    settled = [e for k, e in enumerate(errors) if k >= 30 and abs(k - bounced_at) > 1]
    assert max(settled) < 2.0
    assert errors[bounced_at + 2] < 2.0
    assert 0.0 < track.vel_std_um_s < 2.0 and track.id == 0


def test_a_lost_target_coasts_on_its_prediction_with_growing_uncertainty_then_is_dropped() -> None:
    arena = Arena(box(3000.0))
    tracker = TargetTracker(arena=arena, drop_s=3.0, coast_frames=5)
    for frame in range(50):
        tracker.update([(500.0 + 1.6 * frame, 1500.0, 104.0, True)], frame * 100_000_000)
    stds, xs = [], []
    for frame in range(50, 90):  # unseen from 5 s on
        tracks = tracker.update([], frame * 100_000_000)
        if not tracks:
            break
        (t,) = tracks
        stds.append(t.pos_std_um)
        xs.append(t.x_um)
        assert t.unseen_s == pytest.approx((frame - 49) * 0.1)
    assert len(stds) == 30  # kept for 3 s, then dropped
    assert all(b > a for a, b in zip(stds, stds[1:], strict=False))
    assert xs[-1] == pytest.approx(500.0 + 1.6 * 79, abs=3.0)  # still on its predicted course
    assert tracker.tracks == []


def test_reflecting_a_state_mirrors_its_velocity_and_covariance() -> None:
    s = cv_predict(cv_init(0.0, 0.0, 2.0, 5.0), 1.0, 1.0)
    s.x[2:] = (3.0, -4.0)
    m = np.diag([1.0, -1.0])
    r = cv_reflect(s, (1.0, 2.0), m)
    assert r.x.tolist() == [1.0, 2.0, 3.0, 4.0]
    assert np.allclose(np.linalg.eigvalsh(r.P), np.linalg.eigvalsh(s.P))


def test_an_estimate_inside_a_corner_pocket_still_predicts_the_whole_horizon() -> None:
    """A noisy estimate closer to two walls than its radius, heading into the corner, must not stall the
    prediction (a detector's frame would hang on it)."""
    arena = Arena(box())
    for x, y, vx, vy in [(60.0, 60.0, -10.0, -10.0), (60.0, 500.0, -16.0, 0.0), (990.0, 990.0, 3.0, 1.0)]:
        for mode in (dict(min_step_um=0.1, margin_px=1.5), dict(min_step_um=0.5, margin_px=0.0)):
            for horizon in (0.1, 0.30000000000000004, 240.0):
                traj = trajectory(arena, x, y, vx, vy, 104.0, horizon, **mode)
                assert traj.t_s[-1] >= horizon and len(traj.t_s) < 20_000
