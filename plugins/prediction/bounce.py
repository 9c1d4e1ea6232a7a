"""Prediction of a target's position t seconds ahead, bounces off the world's walls included.

The model is the one a lab sees in the paper's videos and the simulator implements: a target moves in a
straight line at constant velocity until its rim touches a wall or the arena border, and then reflects
specularly about the wall's normal (the gradient of the clearance field), keeping its speed; where the
reflected move is blocked as well (a corner) it reverses. A target's centre therefore lives in the region
whose clearance is at least its radius.

The straight flights are traced with sphere tracing on the clearance field: from a point with clearance c a
target of radius r can move c - r without touching anything, so the steps are long in open space and only
shrink near a wall, where the bounce is then resolved with steps of ``min_step_um``. A prediction over
minutes costs a few hundred steps, not one step per simulated substep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from swarmbus_plugins.simulator.physics import Walls

from swarmbus.config.world import World


class Arena(Walls):
    """The simulator's own clearance field and wall normals (the lookups its targets bounce by), with the world
    and its width, so a prediction follows the same model as the simulation."""

    def __init__(self, world: World, um_per_px: float = 2.0) -> None:
        super().__init__(world, um_per_px)
        self.world = world
        self.width_um = world.width_um


@dataclass
class Trajectory:
    """A predicted trajectory as breakpoints: at time ``t_s[k]`` the target is at ``xy_um[k]`` and moves with
    ``v_um_s[k]`` until ``t_s[k + 1]``; ``reflections[k]`` is the 2x2 map from the initial velocity to that
    velocity (a product of reflections), which carries an uncertainty through the bounces."""

    t_s: np.ndarray
    xy_um: np.ndarray
    v_um_s: np.ndarray
    reflections: np.ndarray

    def at(self, times_s: np.ndarray | float) -> np.ndarray:
        """Positions (um) at the given times (s from the prediction's start; clipped to its horizon)."""
        t = np.atleast_1d(np.asarray(times_s, dtype=float))
        k = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, len(self.t_s) - 1)
        dt = np.clip(t, self.t_s[0], self.t_s[-1]) - self.t_s[k]
        return self.xy_um[k] + self.v_um_s[k] * dt[:, None]

    def reflection_at(self, time_s: float) -> np.ndarray:
        """The 2x2 velocity map in effect at ``time_s``."""
        k = int(np.clip(np.searchsorted(self.t_s, time_s, side="right") - 1, 0, len(self.t_s) - 1))
        return self.reflections[k]

    @property
    def bounces(self) -> int:
        return len(self.t_s) - 2 if len(self.t_s) > 1 else 0


def trajectory(arena: Arena, x_um: float, y_um: float, vx_um_s: float, vy_um_s: float, radius_um: float,
               horizon_s: float, min_step_um: float = 0.1, margin_px: float = 1.5) -> Trajectory:
    """The target's predicted trajectory over ``horizon_s`` (see the module's doc).

    ``margin_px`` = 1.5 with ``min_step_um`` = 0.1 reproduces the simulator's bounces (see the margin below);
    ``margin_px`` = 0 with ``min_step_um`` = 0.5 is several times faster near walls and may pick a
    neighbouring pixel's normal at a bounce (a few degrees off at rounded corners), for long forecasts where
    the velocity estimate's error dominates anyway.

    An estimate whose centre lies closer than its radius to a wall (which a true target never does, but a
    noisy detection at the rim may) is blocked only by moves that take it deeper, so it reflects off the
    wall instead of reversing.
    """
    x, y, vx, vy = float(x_um), float(y_um), float(vx_um_s), float(vy_um_s)
    speed = math.hypot(vx, vy)
    eye = np.eye(2)
    ts, pts, vs, refl = [0.0], [(x, y)], [(vx, vy)], [eye]
    if speed <= 1e-9 or horizon_s <= 0:
        ts.append(max(horizon_s, 0.0) + 1e-9)
        pts.append((x, y))
        vs.append((vx, vy))
        refl.append(eye)
        return Trajectory(np.array(ts), np.array(pts), np.array(vs), np.array(refl))
    m = eye.copy()
    t = 0.0
    r = float(radius_um)
    steps = 0
    max_steps = 200_000
    item, inv_s, height, width = arena.clearance_um.item, 1.0 / arena.s, arena.height_um, arena.width_um
    last_row, last_col = arena.rows - 1, arena.cols - 1
    # Lookups are per pixel, so a point may be up to a pixel's diagonal closer to a wall than its pixel says:
    # long steps stop that much short, and the last stretch is walked in small steps, so the first blocked
    # point lies in the first blocked pixel, as in the simulator's fine substeps (same normal there).
    margin = margin_px * arena.s

    def clear(px: float, py: float) -> float:  # Arena.clearance, inlined for speed
        if not (0.0 <= px <= width and 0.0 <= py <= height):
            return 0.0
        return item(min(int((height - py) * inv_s), last_row), min(int(px * inv_s), last_col))

    while horizon_s - t > 1e-9 and steps < max_steps:
        steps += 1
        step = max(clear(x, y) - r - margin, min_step_um)
        step = min(step, (horizon_s - t) * speed)
        nx_, ny_ = x + vx / speed * step, y + vy / speed * step
        c_next = clear(nx_, ny_)
        # Free, or (for an estimate that starts within its radius of a wall) not moving any deeper.
        if c_next >= r or (c_next >= clear(x, y) and c_next > 0.0):
            x, y, t = nx_, ny_, t + step / speed
            continue
        # The move is blocked: reflect about the wall normal there, or reverse in a corner (as the simulator).
        n0, n1 = arena.normal(nx_, ny_)
        vn = vx * n0 + vy * n1
        rvx, rvy, rm = vx, vy, m
        if vn < 0.0:
            rvx, rvy = vx - 2.0 * vn * n0, vy - 2.0 * vn * n1
            rm = (eye - 2.0 * np.outer((n0, n1), (n0, n1))) @ m
        rx, ry = x + rvx / speed * step, y + rvy / speed * step
        c_refl = clear(rx, ry)
        if c_refl >= r or (c_refl >= clear(x, y) and c_refl > 0.0):
            vx, vy, m = rvx, rvy, rm
            ts.append(t)
            pts.append((x, y))
            vs.append((vx, vy))
            refl.append(m)
            x, y, t = rx, ry, t + step / speed
        else:
            vx, vy, m = -vx, -vy, -m
            # Blocked both ways (an estimate deep in a pocket): wait out the step, so time always advances.
            t += step / speed
            ts.append(t)
            pts.append((x, y))
            vs.append((vx, vy))
            refl.append(m)
    ts.append(max(t, horizon_s) + 1e-9)
    pts.append((x, y))
    vs.append((vx, vy))
    refl.append(m)
    return Trajectory(np.array(ts), np.array(pts), np.array(vs), np.array(refl))


def predict(arena: Arena, x_um: float, y_um: float, vx_um_s: float, vy_um_s: float, radius_um: float,
            t_s: float) -> tuple[float, float, float, float]:
    """Position and velocity ``(x, y, vx, vy)`` of a target ``t_s`` seconds ahead, bounces included."""
    traj = trajectory(arena, x_um, y_um, vx_um_s, vy_um_s, radius_um, t_s)
    (px, py), = traj.at(t_s)
    k = int(np.clip(np.searchsorted(traj.t_s, t_s, side="right") - 1, 0, len(traj.t_s) - 1))
    return float(px), float(py), float(traj.v_um_s[k, 0]), float(traj.v_um_s[k, 1])
