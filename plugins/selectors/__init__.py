"""The builtin selectors: ``shortest_path`` (the paper's path selection strategy, eq. 6)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin

from .shortest_path import ShortestPath, select_shortest

__all__ = ["ShortestPath", "select_shortest"]


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(ShortestPath)
