"""A safe excitation for plant identification: seeded steps and sweeps of alpha_d and gamma_v.

Pure functions. The run is cut into segments of ``segment_s``; each segment is, in a seeded cycle, a step
(a new direction, anywhere on the circle so reversals occur too, at a new pitch level), a direction sweep
(alpha_d turning at +-sweep_rate_rad_s, pitch held) or a pitch sweep (gamma_v ramping between its limits,
direction held). That excites what `swarmbus fit` identifies: latency and heading response (steps),
turn-rate limit (steps and fast sweeps), speed curve (pitch levels and ramps) and drift (all directions).
Safety: gamma_v stays within [gamma_min_rad, gamma_max_rad] (keep gamma_max at or below the swarm's
gamma_m, and the coil driver clamps the field to its own limits); near the arena's border or a wall (within
``margin_um`` of clearance) a direction that does not lead away is replaced by one that does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

STEP, SWEEP_ALPHA, SWEEP_GAMMA = 0, 1, 2


@dataclass(frozen=True)
class Excitation:
    """The excitation's shape; angles in rad, times in s, lengths in um."""

    segment_s: float = 4.0
    gamma_min_rad: float = 0.15
    gamma_max_rad: float = 0.9
    sweep_rate_rad_s: float = 0.8
    margin_um: float = 350.0


@dataclass(frozen=True)
class Segment:
    kind: int
    alpha_rad: float
    gamma_rad: float
    sign: float


def schedule(exc: Excitation, seed: int, n: int) -> list[Segment]:
    """``n`` seeded segments: steps, direction sweeps and pitch sweeps in a shuffled cycle."""
    rng = np.random.default_rng(seed)
    kinds = []
    while len(kinds) < n:
        kinds += list(rng.permutation([STEP, STEP, SWEEP_ALPHA, SWEEP_GAMMA]))
    return [Segment(int(k), float(rng.uniform(-math.pi, math.pi)),
                    float(rng.uniform(exc.gamma_min_rad, exc.gamma_max_rad)), float(rng.choice([-1.0, 1.0])))
            for k in kinds[:n]]


def planned(exc: Excitation, plan: list[Segment], t_s: float) -> tuple[float, float]:
    """The planned (alpha_d, gamma_v) at time ``t_s`` from the start, before the safety check."""
    k = min(int(t_s // exc.segment_s), len(plan) - 1)
    seg, local = plan[k], t_s - k * exc.segment_s
    if seg.kind == SWEEP_ALPHA:
        return seg.alpha_rad + seg.sign * exc.sweep_rate_rad_s * local, seg.gamma_rad
    if seg.kind == SWEEP_GAMMA:
        frac = min(max(local / exc.segment_s, 0.0), 1.0)
        lo, hi = exc.gamma_min_rad, exc.gamma_max_rad
        return seg.alpha_rad, lo + (hi - lo) * (frac if seg.sign > 0 else 1.0 - frac)
    return seg.alpha_rad, seg.gamma_rad


def safe_direction(alpha_rad: float, x_um: float, y_um: float, exc: Excitation,
                   clearance: Callable[[float, float], float]) -> float:
    """``alpha_rad``, or where it would lead closer to a wall within the margin, the way out.

    A planned direction along which the clearance does not fall over the next 20 um is kept, so the
    excitation goes on while the swarm returns; otherwise the way out is the clearance's ascent direction
    (central differences over 20 um).
    """
    here = clearance(x_um, y_um)
    if here >= exc.margin_um:
        return _wrap(alpha_rad)
    d = 20.0
    if clearance(x_um + d * math.cos(alpha_rad), y_um + d * math.sin(alpha_rad)) >= here:
        return _wrap(alpha_rad)
    gx = clearance(x_um + d, y_um) - clearance(x_um - d, y_um)
    gy = clearance(x_um, y_um + d) - clearance(x_um, y_um - d)
    if gx == 0 and gy == 0:
        return _wrap(alpha_rad)
    return math.atan2(gy, gx)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def box_clearance(width_um: float, height_um: float) -> Callable[[float, float], float]:
    """The clearance of an empty rectangular arena: the distance to its nearest border."""
    return lambda x, y: max(0.0, min(x, y, width_um - x, height_um - y))
