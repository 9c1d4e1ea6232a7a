"""The `video` camera node: frames from a device or a video file through cv2.VideoCapture."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Frame
from swarmbus.contract.plugin import Plugin, param


@dataclass
class VideoParams:
    source: str = param("0", "A device index ('0', '1', ...) or the path of a video file to replay")
    fps: float = param(0.0, "Frame rate; 0: a file's own rate (10 if it has none), a device's default", ge=0)
    width: int = param(0, "Requested device frame width in pixels; 0 leaves the device's", ge=0)
    height: int = param(0, "Requested device frame height in pixels; 0 leaves the device's", ge=0)
    exposure: float = param(0.0, "Manual exposure in the device's units (CAP_PROP_EXPOSURE); 0 keeps auto")
    loop: bool = param(False, "Replay a file from the start when it ends; otherwise the run is asked to stop")
    pace: str = param("auto", "File frames per 'clock' (the file's fps against the run's clock), per 'tick' "
                      "(one per tick) or 'auto' (tick under the sim clock, clock under the wall clock)",
                      choices=("auto", "clock", "tick"))
    grayscale: bool = param(True, "Convert colour frames to grayscale before encoding")
    format: str = param("jpeg", "Encoding of the published frame", choices=("jpeg", "png"))
    jpeg_quality: int = param(90, "JPEG quality", ge=1, le=100)
    frame_id: str = param("camera", "frame_id of the published foxglove.CompressedImage")


def encode_image(image: np.ndarray, fmt: str = "jpeg", quality: int = 90, grayscale: bool = True) -> bytes:
    """An image as JPEG or PNG bytes, converted to grayscale first if asked."""
    if grayscale and image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", image, params)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {image.shape} frame as {fmt}")
    return buf.tobytes()


def frame_due(elapsed_ns: int, fps: float) -> int:
    """Index of the file frame that a live camera at ``fps`` shows ``elapsed_ns`` after the first one."""
    return int(math.floor(elapsed_ns * 1e-9 * fps + 1e-9))


class VideoCamera(Plugin):
    """Publishes camera frames from ``cv2.VideoCapture``: a live device or a recorded video replayed as if live.

    Model: a device (``source`` an index) is read once per tick; ``fps``, ``width``, ``height`` and
    ``exposure`` are requested from it where the driver supports them (a refused setting is logged). A file
    (``source`` a path) is replayed as if live. With ``pace = "clock"`` the frame shown at run time t is the
    one at t - t0 in the file at ``fps`` (the file's own rate when 0), so a slow consumer sees dropped
    frames, never a backlog, and the node's ``rate_hz`` should be at least that rate; with ``pace = "tick"``
    each tick shows the next frame, which under the sim clock means one frame per tick at the node's rate
    (``"auto"`` picks tick under sim, clock under wall). At the end a file restarts when ``loop`` is set,
    else the node asks the run to stop. Frames are stamped with the run's clock, converted to grayscale
    (``grayscale``) and published as ``foxglove.CompressedImage`` in ``format`` (``jpeg_quality``).
    Default rate 30 Hz.
    """

    name = "video"
    kind = "camera"
    Params = VideoParams
    outputs = ("frame",)
    default_rate_hz = 30.0

    @classmethod
    def check_config(cls, params: VideoParams, world: Any) -> list[str]:
        """A source that is neither a device index nor an existing file is refused before the run."""
        if not params.source.strip().isdigit() and not Path(params.source).is_file():
            raise SwarmbusError(f"source {params.source!r} is neither a device index nor an existing video file "
                                f"(a relative path is taken from the folder `swarmbus up` runs in)")
        return []

    def __init__(self, params: VideoParams, node: Any) -> None:
        super().__init__(params, node)
        self.cap: Any = None
        self.is_file = not params.source.strip().isdigit()
        self.fps = params.fps
        self._t0_ns: int | None = None
        self._next_index = 0
        self._ended = False
        self.frames_published = 0

    def start(self) -> None:
        p = self.params
        if self.is_file:
            if not Path(p.source).is_file():
                raise SwarmbusError(f"node {self.node.name}: params.source {p.source!r} is neither a device index "
                                    f"nor an existing video file.")
            self.cap = cv2.VideoCapture(p.source)
        else:
            self.cap = cv2.VideoCapture(int(p.source))
        if not self.cap.isOpened():
            raise SwarmbusError(f"node {self.node.name}: cv2.VideoCapture could not open params.source "
                                f"{p.source!r} (a device index or a video file OpenCV can decode).")
        if self.is_file:
            if self.fps <= 0:
                file_fps = self.cap.get(cv2.CAP_PROP_FPS)
                self.fps = file_fps if file_fps and file_fps > 0 and math.isfinite(file_fps) else 10.0
        else:
            self._configure_device()

    def _configure_device(self) -> None:
        p = self.params
        wanted = [(cv2.CAP_PROP_FRAME_WIDTH, p.width, "width"), (cv2.CAP_PROP_FRAME_HEIGHT, p.height, "height"),
                  (cv2.CAP_PROP_FPS, p.fps, "fps")]
        if p.exposure:
            wanted += [(cv2.CAP_PROP_AUTO_EXPOSURE, 0.25, "manual exposure mode"),
                       (cv2.CAP_PROP_EXPOSURE, p.exposure, "exposure")]
        for prop, value, what in wanted:
            if value and not self.cap.set(prop, float(value)):
                self.node.log.warning("camera %s does not support setting %s to %s", p.source, what, value)

    def _pace(self) -> str:
        if self.params.pace != "auto":
            return self.params.pace
        return "tick" if getattr(self.node, "clock_mode", "wall") == "sim" else "clock"

    def on_tick(self, now_ns: int) -> None:
        if self.cap is None or self._ended:
            return
        if not self.is_file:
            ok, image = self.cap.read()
            if not ok:
                self.node.log.warning("camera %s delivered no frame", self.params.source)
                return
            self._publish(image, now_ns)
            return
        if self._pace() == "clock":
            if self._t0_ns is None:
                self._t0_ns = now_ns
            if frame_due(now_ns - self._t0_ns, self.fps) < self._next_index:
                return
            # Skip the frames a live camera would have shown meanwhile (t0 moves on when a loop rewinds).
            while self._next_index < frame_due(now_ns - self._t0_ns, self.fps):
                if not self._grab():
                    return
        image = self._read()
        if image is not None:
            self._publish(image, now_ns)

    def _grab(self) -> bool:
        if self.cap.grab():
            self._next_index += 1
            return True
        return self._at_end()

    def _read(self) -> np.ndarray | None:
        ok, image = self.cap.read()
        if not ok:
            if not self._at_end():
                return None
            ok, image = self.cap.read()
            if not ok:
                return None
        self._next_index += 1
        return image

    def _at_end(self) -> bool:
        """The file ended: rewind when looping (True: go on), else ask the run to stop (False)."""
        if self.params.loop and self._next_index > 0:
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            if self._t0_ns is not None:
                self._t0_ns += int(round(self._next_index / self.fps * 1e9))
            self._next_index = 0
            return True
        self._ended = True
        self.node.log.info("video file %s ended after %d frames", self.params.source, self._next_index)
        self.node.request_stop(f"video file {self.params.source} ended")
        return False

    def _publish(self, image: np.ndarray, now_ns: int) -> None:
        p = self.params
        data = encode_image(image, p.format, p.jpeg_quality, p.grayscale)
        self.node.publish("frame", Frame.from_bytes(now_ns, data, p.format, p.frame_id))
        self.frames_published += 1

    def close(self) -> None:
        if self.cap is not None:
            self.cap.release()
            self.cap = None
