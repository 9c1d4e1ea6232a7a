"""The builtin ``simulator`` actuator: the virtual rig (swarm and target physics and a rendered camera)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    from swarmbus_plugins.simulator.node import Simulator

    register(Simulator)
