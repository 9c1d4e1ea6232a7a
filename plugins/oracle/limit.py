"""The limit of any selection strategy: the least time in which a swarm could track every target of a run,
knowing the targets' true trajectories (offline, from the simulator's truth).

The targets' motion does not depend on the swarm until it tracks them, so their whole trajectories follow
from their first recorded truth (positions and velocities) and the simulator's own target physics
(:func:`swarmbus_plugins.simulator.physics.step_target`, same substep and clearance raster), also past the
time the run tracked them. The ideal swarm starts where the run's swarm started, moves at the simulator's
top speed v_max along the shortest path that keeps its contact radius from every wall (the exact
visibility-graph planner, reached through the contract's ``plan_once``), turns instantly, and tracks a
target as soon as its centre is within the target's radius, as the simulator does.

For one visiting order each leg's meeting time is the earliest t with t_prev + (D(p_prev, q(t)) - r) / v <= t
(D the buffered shortest distance, q the target's true position, p_prev the last target's centre at its
meeting, r the radii of both, since the swarm need only come within a target's radius of its centre). While targets are slower than the swarm,
t - t_prev - (D - r) / v rises strictly with t (D changes at most at the target's speed), so bisection finds
it exactly (to ``tol_s``); the least makespan over every order (3 targets: 6 orders) is the limit. It is a
lower bound for any strategy on the simulated plant: the real swarm has heading and speed lags, a latency,
and a buffer larger than its contact radius.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from swarmbus_plugins.simulator.physics import TargetState, Walls, step_target

from swarmbus.config.world import World


@dataclass
class TruthTargets:
    """Every target's true trajectory sampled every ``dt_s``: ``xy_um[k, i]`` for target ``ids[i]`` at ``k * dt_s``."""

    ids: list[int]
    dt_s: float
    xy_um: np.ndarray
    radius_um: list[float]

    def at(self, index: int, t_s: float) -> np.ndarray:
        """Target ``ids[index]``'s position at ``t_s`` (linear between samples, clipped to the horizon)."""
        f = min(max(t_s / self.dt_s, 0.0), len(self.xy_um) - 1.0)
        k = min(int(f), len(self.xy_um) - 2)
        a = f - k
        return (1.0 - a) * self.xy_um[k, index] + a * self.xy_um[k + 1, index]


def true_trajectories(world: World, targets: Sequence[dict], horizon_s: float, substep_s: float = 0.01,
                      physics_um_per_px: float = 2.0, sample_s: float = 0.1) -> TruthTargets:
    """The targets' trajectories from their first truth (``{id, x_um, y_um, vx_um_s, vy_um_s, radius_um}``)
    by the simulator's target physics, untracked, sampled every ``sample_s``."""
    walls = Walls(world, physics_um_per_px)
    states = [TargetState(int(t["id"]), float(t["x_um"]), float(t["y_um"]), float(t.get("vx_um_s", 0.0)),
                          float(t.get("vy_um_s", 0.0)), float(t["radius_um"])) for t in targets]
    per_sample = max(1, int(round(sample_s / substep_s)))
    n = int(math.ceil(horizon_s / sample_s)) + 1
    xy = np.empty((n, len(states), 2))
    for k in range(n):
        xy[k] = [(s.x_um, s.y_um) for s in states]
        for _ in range(per_sample):
            for s in states:
                step_target(s, walls, substep_s)
    return TruthTargets([s.id for s in states], per_sample * substep_s, xy, [s.radius_um for s in states])


@dataclass
class Limit:
    """The least makespan (s), the order achieving it and each meeting's time (s)."""

    makespan_s: float
    order: list[int]
    meetings_s: list[float]


def least_makespan(distance: Callable[[np.ndarray, np.ndarray], float], start_um: Sequence[float],
                   truth: TruthTargets, speed_um_s: float, horizon_s: float, tol_s: float = 0.02) -> Limit:
    """The least time to track every target over all visiting orders (see the module's doc)."""
    memo: dict[tuple[int, ...], tuple[float, np.ndarray]] = {}
    start = np.asarray(start_um, dtype=float)

    def leg(prefix: tuple[int, ...]) -> tuple[float, np.ndarray]:
        if prefix in memo:
            return memo[prefix]
        if len(prefix) == 1:
            t0, p0 = 0.0, start
        else:
            t0, p0 = leg(prefix[:-1])
        i = prefix[-1]
        # The swarm need only come within the radius r of a target's centre, so a leg from the last target
        # (whose centre it was within r_prev of) is at least D(centre, q) - r_prev - r: a lower bound.
        r = truth.radius_um[i] + (truth.radius_um[prefix[-2]] if len(prefix) > 1 else 0.0)
        if not math.isfinite(t0):
            memo[prefix] = (math.inf, p0)
            return memo[prefix]

        def slack(t: float) -> float:
            return t - t0 - max(distance(p0, truth.at(i, t)) - r, 0.0) / speed_um_s

        if slack(t0) >= 0.0:
            out = (t0, truth.at(i, t0))
        elif slack(horizon_s) < 0.0:
            out = (math.inf, p0)
        else:
            lo, hi = t0, horizon_s
            while hi - lo > tol_s:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if slack(mid) >= 0.0 else (mid, hi)
            out = (hi, truth.at(i, hi))
        memo[prefix] = out
        return out

    best = Limit(math.inf, [], [])
    for perm in itertools.permutations(range(len(truth.ids))):
        times = [leg(perm[: k + 1])[0] for k in range(len(perm))]
        if times and times[-1] < best.makespan_s:
            best = Limit(times[-1], [truth.ids[i] for i in perm], times)
    return best
