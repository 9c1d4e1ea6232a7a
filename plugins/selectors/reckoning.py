"""Intercepts and visiting orders of moving targets: the mathematics of the `intercept` and `tour` selectors.

A target's future is a :class:`Forecast`: its predicted positions (bounces included) sampled every ``dt_s``
up to a horizon. The swarm leaves a point at a time and moves along the shortest buffered path (a
:class:`~.travel.TravelMap`) at a speed v; it meets a target at the earliest sampled time t at which it can
be within ``reach_um`` of the target's predicted position, t >= t_start + (d(t) - reach) / v, refined
between the two samples around the crossing. As long as the swarm is faster than the target that earliest
time is where the swarm should aim: every later meeting is reachable too.

A visiting order is a chain of such meetings, each leg starting where and when the last ended; its
makespan is the time of the last meeting. :func:`best_tour` tries every order up to ``exhaustive_max``
targets (6! = 720 chains, with their common prefixes computed once) and otherwise builds the order greedily
(always the earliest next meeting) and improves it by swapping pairs while that shortens the makespan.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .travel import TravelMap


@dataclass
class Forecast:
    """Predicted positions ``xy_um`` (K, 2) of target ``target_id`` at ``times_s`` (K,) after the reference time."""

    target_id: int
    times_s: np.ndarray
    xy_um: np.ndarray
    radius_um: float
    #: The travel map's cells of ``xy_um`` (filled on first use; the same for every leg to this target).
    cells: tuple[np.ndarray, np.ndarray] | None = None

    def at(self, t_s: float) -> np.ndarray:
        """The position at ``t_s`` by linear interpolation between samples (clipped to the horizon)."""
        return np.array([np.interp(t_s, self.times_s, self.xy_um[:, 0]), np.interp(t_s, self.times_s, self.xy_um[:, 1])])


@dataclass
class Meeting:
    """One leg: the swarm meets ``target_id`` at ``t_s`` (from the reference time) at ``xy_um``; ``t_s`` is inf
    and ``reason`` says why when it cannot within the horizon."""

    target_id: int
    t_s: float
    xy_um: np.ndarray
    reason: str = ""

    @property
    def reachable(self) -> bool:
        return bool(np.isfinite(self.t_s))


def meet(travel: TravelMap, start_um: Sequence[float], start_t_s: float, fc: Forecast, speed_um_s: float,
         reach_um: float) -> Meeting:
    """The earliest meeting of a swarm leaving ``start_um`` at ``start_t_s`` with the forecast target."""
    if fc.cells is None:
        fc.cells = travel.nodes(fc.xy_um)
    d = travel.distances(np.asarray(start_um, dtype=float), fc.xy_um, fc.cells)
    if not np.isfinite(d).any():
        return Meeting(fc.target_id, np.inf, fc.xy_um[0], "no buffered path leads to any of its predicted positions "
                                                          "(walled off from the swarm)")
    arrive = start_t_s + np.maximum(d - reach_um, 0.0) / max(speed_um_s, 1e-9)
    slack = fc.times_s - arrive
    ok = (slack >= 0.0) & (fc.times_s >= start_t_s)
    if not ok.any():
        return Meeting(fc.target_id, np.inf, fc.xy_um[-1],
                       f"not met within the {fc.times_s[-1]:.0f} s horizon at {speed_um_s:.1f} um/s")
    k = int(np.argmax(ok))
    t = float(max(fc.times_s[k], start_t_s)) if k == 0 else float(fc.times_s[k])
    if k > 0 and np.isfinite(slack[k - 1]) and slack[k - 1] < 0.0:
        # slack rises from negative to non-negative between the samples: its zero, linearly.
        f = slack[k - 1] / (slack[k - 1] - slack[k])
        t = float(fc.times_s[k - 1] + f * (fc.times_s[k] - fc.times_s[k - 1]))
        t = max(t, start_t_s)
    return Meeting(fc.target_id, t, fc.at(t))


def chain(travel: TravelMap, start_um: Sequence[float], forecasts: dict[int, Forecast], order: Sequence[int],
          speed_um_s: float, reach_um: float) -> list[Meeting]:
    """The meetings of one visiting order (stops at the first unreachable leg, which is included)."""
    legs: list[Meeting] = []
    at, t = np.asarray(start_um, dtype=float), 0.0
    for tid in order:
        m = meet(travel, at, t, forecasts[tid], speed_um_s, reach_um)
        legs.append(m)
        if not m.reachable:
            break
        at, t = m.xy_um, m.t_s
    return legs


def makespan(legs: list[Meeting], n: int) -> float:
    """The time of the last meeting, inf when a leg is unreachable or the chain is short of ``n`` legs."""
    return legs[-1].t_s if len(legs) == n and legs and legs[-1].reachable else np.inf


def best_tour(travel: TravelMap, start_um: Sequence[float], forecasts: dict[int, Forecast], speed_um_s: float,
              reach_um: float, exhaustive_max: int = 6, first: int | None = None) -> tuple[list[int], list[Meeting]]:
    """The visiting order of least makespan and its meetings (see the module's doc); ``first`` fixes the
    first target. When no order reaches every target, the order that reaches the most targets soonest."""
    ids = sorted(forecasts)
    if not ids:
        return [], []
    rest = [i for i in ids if i != first] if first is not None else ids
    if len(ids) <= exhaustive_max:
        return _exhaustive(travel, start_um, forecasts, speed_um_s, reach_um, ids, first, rest)
    order = _greedy(travel, start_um, forecasts, speed_um_s, reach_um, first, rest)
    return _improve(travel, start_um, forecasts, speed_um_s, reach_um, order, fixed=1 if first is not None else 0)


def _score(legs: list[Meeting], n: int) -> tuple[int, float]:
    reached = sum(1 for m in legs if m.reachable)
    return (-reached, legs[reached - 1].t_s if reached else np.inf)


def _exhaustive(travel: TravelMap, start_um: Sequence[float], forecasts: dict[int, Forecast], speed: float,
                reach: float, ids: list[int], first: int | None, rest: list[int]) -> tuple[list[int], list[Meeting]]:
    memo: dict[tuple[int, ...], Meeting] = {}

    def legs_of(order: tuple[int, ...]) -> list[Meeting]:
        out: list[Meeting] = []
        at, t = np.asarray(start_um, dtype=float), 0.0
        for k in range(len(order)):
            key = order[: k + 1]
            m = memo.get(key)
            if m is None:
                m = memo[key] = meet(travel, at, t, forecasts[order[k]], speed, reach)
            out.append(m)
            if not m.reachable:
                break
            at, t = m.xy_um, m.t_s
        return out

    best: tuple[tuple[int, float], list[int], list[Meeting]] | None = None
    for perm in itertools.permutations(rest):
        order = ((first,) if first is not None else ()) + perm
        legs = legs_of(order)
        score = _score(legs, len(ids))
        if best is None or score < best[0]:
            best = (score, list(order), legs)
    assert best is not None
    return best[1], best[2]


def _greedy(travel: TravelMap, start_um: Sequence[float], forecasts: dict[int, Forecast], speed: float,
            reach: float, first: int | None, rest: list[int]) -> list[int]:
    order: list[int] = [first] if first is not None else []
    at, t = np.asarray(start_um, dtype=float), 0.0
    if first is not None:
        m = meet(travel, at, t, forecasts[first], speed, reach)
        if m.reachable:
            at, t = m.xy_um, m.t_s
    left = list(rest)
    while left:
        ms = [meet(travel, at, t, forecasts[i], speed, reach) for i in left]
        k = int(np.argmin([m.t_s for m in ms]))
        order.append(left.pop(k))
        if ms[k].reachable:
            at, t = ms[k].xy_um, ms[k].t_s
    return order


def _improve(travel: TravelMap, start_um: Sequence[float], forecasts: dict[int, Forecast], speed: float,
             reach: float, order: list[int], fixed: int, max_rounds: int = 20) -> tuple[list[int], list[Meeting]]:
    n = len(order)
    legs = chain(travel, start_um, forecasts, order, speed, reach)
    score = _score(legs, n)
    for _ in range(max_rounds):
        improved = False
        for i in range(fixed, n):
            for j in range(i + 1, n):
                cand = order.copy()
                cand[i], cand[j] = cand[j], cand[i]
                c_legs = chain(travel, start_um, forecasts, cand, speed, reach)
                c_score = _score(c_legs, n)
                if c_score < score:
                    order, legs, score, improved = cand, c_legs, c_score, True
        if not improved:
            break
    return order, legs
