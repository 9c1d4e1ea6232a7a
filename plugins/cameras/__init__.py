"""Camera plugins: `video` (cv2.VideoCapture over a device or a recorded video), `pylon` (Basler cameras through
pypylon) and `genicam` (any GenICam camera through harvesters and its vendor's GenTL producer)."""

from __future__ import annotations

from collections.abc import Callable

from swarmbus_plugins.cameras.genicam import GenICamCamera
from swarmbus_plugins.cameras.pylon import PylonCamera
from swarmbus_plugins.cameras.video import VideoCamera

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin


@hookimpl
def register_plugins(register: Callable[[type[Plugin]], None]) -> None:
    register(VideoCamera)
    register(PylonCamera)
    register(GenICamCamera)
