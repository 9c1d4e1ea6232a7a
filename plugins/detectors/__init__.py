"""Detector plugins: `blob` (OpenCV on camera frames) and `truth` (the simulator's ground truth)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.detectors.truth import TruthDetector

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(BlobDetector)
    register(TruthDetector)
