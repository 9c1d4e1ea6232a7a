"""The builtin selectors: ``shortest_path`` (the paper's path selection strategy, eq. 6), and the predictive
``intercept`` (earliest meeting with a moving target) and ``tour`` (the visiting order that tracks every target
soonest)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin

from .intercept import InterceptSelector, choose_intercept
from .shortest_path import ShortestPath, select_shortest
from .tour import TourSelector, choose_tour

__all__ = ["InterceptSelector", "ShortestPath", "TourSelector", "choose_intercept", "choose_tour", "select_shortest"]


@hookimpl
def register_metrics(register: Callable[[str, Callable[..., Any]], None]) -> None:
    from swarmbus_plugins.prediction.accuracy import prediction_metrics, selection_metrics

    register("prediction", prediction_metrics)
    register("selection", selection_metrics)


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(ShortestPath)
    register(InterceptSelector)
    register(TourSelector)
