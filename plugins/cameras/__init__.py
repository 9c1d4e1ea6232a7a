"""Camera plugins: `video` (cv2.VideoCapture over a device or a recorded video)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus_plugins.cameras.video import VideoCamera

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(VideoCamera)
