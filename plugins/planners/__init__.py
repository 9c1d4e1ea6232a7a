"""The builtin planners: ``orrt_star`` (the paper's ORRT*), ``rrt_star`` (OMPL's RRT*, the paper's baseline),
``ompl`` (any OMPL geometric planner by name) and ``visgraph`` (the exact shortest path)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin

from .plugins import PLANNER_PLUGINS, OMPLPlanner, ORRTStar, RRTStar, VisGraph

__all__ = ["ORRTStar", "OMPLPlanner", "RRTStar", "VisGraph"]


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    for cls in PLANNER_PLUGINS:
        register(cls)
