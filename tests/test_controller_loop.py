"""Closed loop over the simulator's physics: both controllers follow a square and a circle with bounded error."""

from __future__ import annotations

import math

import numpy as np
import pytest
from swarmbus_plugins.controllers import loop
from swarmbus_plugins.controllers.follower import Pid, Shaping, SlidingMode
from swarmbus_plugins.paths.fixed import circle, square
from swarmbus_plugins.simulator.physics import SwarmModel

# lag, motion noise and a fluid flow the controller has to reject (as in profiles/ab/circle-base.toml)
RIG = loop.Rig(model=SwarmModel(tau_heading_s=0.5, noise_um_sqrt_s=5.0, heading_noise_rad_sqrt_s=0.2,
                                drift_um_s=(8.0, 4.0), swirl_um_s=6.0, swirl_cell_um=800.0),
               detect_noise_um=1.0)
SQUARE = square((1000.0, 1000.0), 600.0)
CIRCLE = circle((1000.0, 1000.0), 500.0, 72, start_rad=-math.pi / 2)
LAWS = {"sm": (SlidingMode(), 0.0), "pid": (Pid(), 0.2)}


@pytest.mark.parametrize("law", sorted(LAWS))
@pytest.mark.parametrize(("shape", "mean_bound", "max_bound"), [("square", 15.0, 60.0), ("circle", 12.0, 40.0)])
def test_follows_the_path_with_bounded_error(law: str, shape: str, mean_bound: float, max_bound: float) -> None:
    pts = SQUARE if shape == "square" else CIRCLE
    chosen, tau = LAWS[law]
    for seed in (1, 2, 3):
        r = loop.run(chosen, Shaping(), pts, seed=seed, duration_s=120.0, rig=RIG, derivative_tau_s=tau)
        assert r.finished, f"{law} did not finish the {shape} (seed {seed})"
        assert r.mean_error_um < mean_bound
        assert r.max_error_um < max_bound
        # the whole path was travelled: the swarm ended near the last key point
        assert math.hypot(*(r.xy_um[-1] - pts[-1])) < 30.0


def test_without_steering_the_flow_carries_the_swarm_off_the_path() -> None:
    r = loop.run(SlidingMode(), Shaping(c_d=0.0, e_far_um=1e9), CIRCLE, seed=1, duration_s=120.0, rig=RIG)
    assert r.max_error_um > 100.0


def test_a_far_start_is_caught_up_perpendicularly() -> None:
    r = loop.run(SlidingMode(), Shaping(), SQUARE, seed=1, duration_s=120.0, rig=RIG,
                 start_um=(1000.0, 400.0), start_heading_rad=0.0)
    assert r.error_um[0] == pytest.approx(300.0, abs=1.0)
    assert r.finished
    assert np.median(r.error_um[len(r.error_um) // 2:]) < 15.0


def test_same_seed_same_trajectory() -> None:
    a = loop.run(SlidingMode(), Shaping(), CIRCLE, seed=4, duration_s=20.0, rig=RIG)
    b = loop.run(SlidingMode(), Shaping(), CIRCLE, seed=4, duration_s=20.0, rig=RIG)
    assert np.array_equal(a.xy_um, b.xy_um)
