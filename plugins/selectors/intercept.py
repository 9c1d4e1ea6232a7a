"""The `intercept` selector: chase the target the swarm can meet soonest, and aim where it will be met."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmbus.contract.plugin import param

from .predictive import PredictiveParams, PredictiveSelector
from .reckoning import Forecast, Meeting
from .travel import TravelMap


def choose_intercept(direct: dict[int, Meeting], current: int | None, hysteresis_s: float) -> int | None:
    """The target of earliest meeting; the ``current`` one is kept unless another is met more than
    ``hysteresis_s`` sooner (or it is no longer reachable). None when no target can be met."""
    reachable = {i: m for i, m in direct.items() if m.reachable}
    if not reachable:
        return None
    best = min(reachable, key=lambda i: (reachable[i].t_s, i))
    if current in reachable and reachable[current].t_s <= reachable[best].t_s + hysteresis_s:
        return current
    return best


@dataclass
class InterceptParams(PredictiveParams):
    hysteresis_s: float = param(3.0, "the immediate target changes only for a meeting more than this sooner (s)",
                                ge=0.0)


class InterceptSelector(PredictiveSelector):
    """Chooses the target the swarm can meet earliest and follows the path to the meeting point.

    Every ``candidates`` message: each active target (from the latest ``targets``, with the detector's
    velocity) is forecast ``horizon_s`` ahead, bounces off the world's walls included; the swarm, from its
    latest detected position, moves along the shortest buffered path at its measured speed (the displacement
    over ``speed_window_s``, averaged over ``speed_tau_s``; ``speed_um_s`` until measured); it meets a target
    at the earliest time it can be within ``reach_fraction`` of the target's radius of its predicted centre.
    The immediate target is the one met earliest; it changes only when another is met more than
    ``hysteresis_s`` sooner, so it does not flip on noise. Each target's meeting point is published on
    ``aim``: a planner that reads it (every planner built on swarmbus's planner base does) plans there, and
    the selected path is the candidate to the immediate target. A target that cannot be met within the
    horizon is reported as unreachable (``intercepts[].reachable`` false, with the reason); with no
    reachable target the shortest candidate is taken, as the paper's selection would.
    """

    name = "intercept"
    Params = InterceptParams

    def decide(self, travel: TravelMap, start_um: np.ndarray, forecasts: dict[int, Forecast], speed: float,
               reach: float, direct: dict[int, Meeting]) -> tuple[int | None, list[int], float]:
        chosen = choose_intercept(direct, self.current, self.params.hysteresis_s)
        order = sorted(direct, key=lambda i: (direct[i].t_s, i))
        if chosen is not None:
            order = [chosen] + [i for i in order if i != chosen]
        return chosen, order, direct[chosen].t_s if chosen is not None else float("inf")
