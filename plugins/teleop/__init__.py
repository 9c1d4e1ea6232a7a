"""Teleoperation: `teleop`, the controller a person steers from `swarmbus teleop` (keyboard or gamepad)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus_plugins.teleop.node import Teleop

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(Teleop)
