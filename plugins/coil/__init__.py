"""The `coil` actuator: a three-axis Helmholtz coil driven with a rotating field, with safety and backends."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus_plugins.coil.driver import CoilDriver

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(CoilDriver)
