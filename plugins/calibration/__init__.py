"""Calibration plugins: `axes_probe`, the excitation that `swarmbus calibrate axes` drives the swarm with."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus_plugins.calibration.probe import AxesProbe

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(AxesProbe)
