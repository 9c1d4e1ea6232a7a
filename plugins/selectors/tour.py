"""The `tour` selector: the visiting order of all remaining targets that tracks the last one soonest."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmbus.contract.plugin import param

from .predictive import PredictiveParams, PredictiveSelector
from .reckoning import Forecast, Meeting, best_tour, makespan
from .travel import TravelMap


def choose_tour(travel: TravelMap, start_um: np.ndarray, forecasts: dict[int, Forecast], speed: float, reach: float,
                current: int | None, hysteresis_s: float, exhaustive_max: int = 6) -> tuple[list[int], float]:
    """The order of least makespan and that makespan; an order that starts with the ``current`` target is
    kept unless the best one is more than ``hysteresis_s`` shorter."""
    order, legs = best_tour(travel, start_um, forecasts, speed, reach, exhaustive_max)
    span = makespan(legs, len(forecasts))
    if current is not None and current in forecasts and order and order[0] != current:
        keep, keep_legs = best_tour(travel, start_um, forecasts, speed, reach, exhaustive_max, first=current)
        keep_span = makespan(keep_legs, len(forecasts))
        if keep_legs and keep_legs[0].reachable and keep_span <= span + hysteresis_s:
            return keep, keep_span
    return order, span


@dataclass
class TourParams(PredictiveParams):
    hysteresis_s: float = param(3.0, "the first target of the order changes only for a makespan more than this "
                                "shorter (s)", ge=0.0)
    exhaustive_max: int = param(6, "up to this many targets every order is tried; beyond, a greedy order "
                                "improved by pair swaps", ge=1, le=8)


class TourSelector(PredictiveSelector):
    """Plans the order of all remaining targets that minimises the time until the last one is tracked, re-decided
    every cycle from the targets' predictions, and executes its first leg as `intercept` does.

    Forecasts, the swarm's measured speed and meetings are those of `intercept` (see there). An order is a
    chain of meetings, each leg starting at the previous meeting's place and time; its makespan is the time of
    the last meeting. Up to ``exhaustive_max`` targets every order is tried (3 targets: 6 orders, 15 legs);
    beyond, the order is built greedily (always the earliest next meeting) and improved by swapping pairs
    while the makespan shrinks (a local optimum, stated as such). The first target of the order changes only
    when the best order is more than ``hysteresis_s`` shorter than the best one that keeps it. Its meeting
    point is the aim the planner plans to; ``order`` and ``makespan_s`` are reported with the path. When no
    order reaches every target, the one that reaches the most, soonest, is taken; unreachable targets are
    reported as such in ``intercepts``.
    """

    name = "tour"
    Params = TourParams

    def decide(self, travel: TravelMap, start_um: np.ndarray, forecasts: dict[int, Forecast], speed: float,
               reach: float, direct: dict[int, Meeting]) -> tuple[int | None, list[int], float]:
        order, span = choose_tour(travel, start_um, forecasts, speed, reach, self.current, self.params.hysteresis_s,
                                  self.params.exhaustive_max)
        first = order[0] if order and direct[order[0]].reachable else None
        return first, order, span
