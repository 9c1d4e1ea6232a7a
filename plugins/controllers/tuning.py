"""Gain tuning for ``sm`` and ``pid`` by one procedure and one budget, so that a comparison is fair.

Each evaluation is a set of simulated runs of the in-process loop (:mod:`.loop`) over the same few seeds
(common random numbers); its cost is the mean distance error plus ``max_weight`` times the maximum error,
averaged over the seeds, plus a penalty for a path not finished in time. The search is a scrambled Sobol
sequence over each controller's box of gains (log scale) followed by a compass (pattern) search from the best
point, with the same number of evaluations for every controller.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import qmc
from swarmbus_plugins.controllers import loop
from swarmbus_plugins.controllers.nodes import law_of


@dataclass(frozen=True)
class Gain:
    """One tuned parameter: its name in the plugin's params and its search box (log scale)."""

    name: str
    low: float
    high: float


#: The tuned gains of each controller: the same number of dimensions, boxes of comparable effective gain.
SPACES: dict[str, tuple[Gain, ...]] = {
    "sm": (Gain("k", 0.05, 20.0), Gain("c_i", 1e-4, 5.0), Gain("eps", 0.1, 200.0),
           Gain("boundary_um", 0.5, 500.0), Gain("c_v", 1e-4, 0.1)),
    "pid": (Gain("kp", 0.05, 20.0), Gain("ki", 0.001, 10.0), Gain("kd", 0.01, 20.0),
            Gain("derivative_tau_s", 0.01, 1.0), Gain("c_v", 1e-4, 0.1)),
}


@dataclass(frozen=True)
class Study:
    """What one evaluation simulates: the path, the rig, the fixed params and the run length."""

    path_um: np.ndarray
    rig: loop.Rig
    duration_s: float
    #: Params every controller shares (lambda, cases, saturations, pitch law), as in the base profile.
    shared: dict[str, Any] = field(default_factory=dict)
    #: Params fixed per controller (e.g. c_m) besides the tuned ones.
    fixed: dict[str, dict[str, Any]] = field(default_factory=dict)
    max_weight: float = 0.25
    #: A run that has not finished the path by then pays time_penalty per missing second.
    time_budget_s: float = math.inf
    time_penalty: float = 2.0
    world: Any = None
    start_um: tuple[float, float] | None = None
    start_heading_rad: float | None = None


@dataclass
class Score:
    """The cost of one set of gains and the figures it came from (per seed)."""

    cost: float
    mean_um: list[float]
    max_um: list[float]
    finish_s: list[float]


def params_for(plugin: str, gains: dict[str, float], study: Study) -> dict[str, Any]:
    """The full params table of a controller node with these gains."""
    return {**study.shared, **study.fixed.get(plugin, {}), **gains}


def evaluate(plugin: str, gains: dict[str, float], study: Study, seeds: Sequence[int]) -> Score:
    """Simulate the study once per seed with these gains and score the runs."""
    law, shaping, tau = law_of(plugin, params_for(plugin, gains, study))
    means, maxes, finishes, costs = [], [], [], []
    for seed in seeds:
        r = loop.run(law, shaping, study.path_um, seed=seed, duration_s=study.duration_s, rig=study.rig,
                     world=study.world, derivative_tau_s=tau, start_um=study.start_um,
                     start_heading_rad=study.start_heading_rad)
        finish = r.finish_s if r.finished else study.duration_s
        late = max(0.0, finish - study.time_budget_s) + (0.0 if r.finished else study.duration_s)
        costs.append(r.mean_error_um + study.max_weight * r.max_error_um + study.time_penalty * late)
        means.append(r.mean_error_um)
        maxes.append(r.max_error_um)
        finishes.append(finish if r.finished else math.nan)
    return Score(float(np.mean(costs)), means, maxes, finishes)


def _decode(space: Sequence[Gain], z: np.ndarray) -> dict[str, float]:
    return {g.name: float(math.exp(math.log(g.low) + zi * (math.log(g.high) - math.log(g.low))))
            for g, zi in zip(space, np.clip(z, 0.0, 1.0), strict=True)}


@dataclass
class TuneResult:
    """The best gains found, their score and the history of every evaluation (unit-box point, cost)."""

    plugin: str
    gains: dict[str, float]
    score: Score
    history: list[tuple[list[float], float]]


def tune(plugin: str, study: Study, seeds: Sequence[int], n_global: int = 64, n_local: int = 32,
         search_seed: int = 0, jobs: int = 1,
         progress: Callable[[int, float, dict[str, float]], None] | None = None) -> TuneResult:
    """Tune ``plugin``'s gains with ``n_global`` Sobol points then ``n_local`` compass-search evaluations."""
    space = SPACES[plugin]
    dim = len(space)
    history: list[tuple[list[float], float]] = []
    scores: dict[tuple[float, ...], Score] = {}
    best: tuple[float, np.ndarray] = (math.inf, np.full(dim, 0.5))

    def run_batch(points: list[np.ndarray], pool: ProcessPoolExecutor | None) -> list[Score]:
        args = [(plugin, _decode(space, z), study, tuple(seeds)) for z in points]
        if pool is None:
            return [evaluate(*a) for a in args]
        return list(pool.map(_evaluate_args, args))

    def record(points: list[np.ndarray], results: list[Score]) -> None:
        nonlocal best
        for z, sc in zip(points, results, strict=True):
            history.append(([float(v) for v in z], sc.cost))
            scores[tuple(np.round(z, 12))] = sc
            if sc.cost < best[0]:
                best = (sc.cost, z.copy())
            if progress:
                progress(len(history), sc.cost, _decode(space, z))

    pool = ProcessPoolExecutor(jobs) if jobs > 1 else None
    try:
        sobol = qmc.Sobol(dim, scramble=True, seed=search_seed)
        points = list(sobol.random(n_global))
        record(points, run_batch(points, pool))
        step = 0.125
        used = 0
        while used < n_local and step > 1e-3:
            centre = best[1]
            candidates = []
            for d in range(dim):
                for sign in (1.0, -1.0):
                    z = centre.copy()
                    z[d] = min(1.0, max(0.0, z[d] + sign * step))
                    if tuple(np.round(z, 12)) not in scores:
                        candidates.append(z)
            candidates = candidates[: n_local - used]
            if not candidates:
                step /= 2
                continue
            before = best[0]
            record(candidates, run_batch(candidates, pool))
            used += len(candidates)
            if best[0] >= before:
                step /= 2
    finally:
        if pool is not None:
            pool.shutdown()
    z = best[1]
    return TuneResult(plugin, _decode(space, z), scores[tuple(np.round(z, 12))], history)


def _evaluate_args(args: tuple[str, dict[str, float], Study, tuple[int, ...]]) -> Score:
    return evaluate(*args)
