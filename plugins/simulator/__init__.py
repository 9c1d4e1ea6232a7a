"""The builtin ``simulator`` actuator: the virtual rig (swarm and target physics and a rendered camera)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    from swarmbus_plugins.simulator.node import Simulator

    register(Simulator)


@hookimpl
def register_fitters(register: Callable[[str, Callable[..., object]], None]) -> None:
    from swarmbus_plugins.simulator.fitter import fit_simulator

    register("simulator", fit_simulator)
