"""The builtin ``excite`` controller: a safe excitation of a rig for plant identification (`swarmbus fit`)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    from swarmbus_plugins.excitation.node import Excite

    register(Excite)
