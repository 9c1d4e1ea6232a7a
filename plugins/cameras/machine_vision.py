"""What the machine-vision camera plugins share: their parameters, the device-to-host clock, and a grab loop
that survives a camera that stops delivering or is unplugged.

A vendor plugin (`pylon`, `genicam`) supplies only three calls: open the device and apply the settings,
grab one image (with the device's timestamp), and close. Everything else lives here: a frame is grabbed
once per tick and published as ``foxglove.CompressedImage``; a grab that fails or times out is counted, a
device that keeps failing (or vanishes) is closed and reopened every ``reconnect_s`` until it answers
again, and each change is logged once in a sentence a person at the rig understands.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Frame
from swarmbus.contract.plugin import Plugin, param

PIXEL_FORMATS = ("Mono8", "Mono10", "Mono12", "Mono16", "BayerRG8", "BayerBG8", "BayerGB8", "BayerGR8", "RGB8",
                 "BGR8")


@dataclass
class MachineVisionParams:
    """Settings every machine-vision camera takes; 0 or an empty string leaves the device's own value."""

    serial: str = param("", "Serial number of the camera to open; empty: the first camera found")
    exposure_us: float = param(0.0, "Exposure time in microseconds; 0 keeps the camera's", ge=0)
    gain_db: float = param(-1.0, "Analogue gain in dB; negative keeps the camera's")
    fps: float = param(10.0, "Acquisition frame rate the camera is asked for (the paper's camera: 10 fps)", ge=0)
    width: int = param(0, "Region of interest: width in pixels; 0 keeps the camera's", ge=0)
    height: int = param(0, "Region of interest: height in pixels; 0 keeps the camera's", ge=0)
    offset_x: int = param(0, "Region of interest: left edge in pixels", ge=0)
    offset_y: int = param(0, "Region of interest: top edge in pixels", ge=0)
    pixel_format: str = param("Mono8", "Pixel format the camera delivers", choices=PIXEL_FORMATS)
    features: dict[str, Any] = param({}, "Further GenICam features set at open, by name (e.g. ReverseX = true)")
    grab_timeout_s: float = param(0.5, "Longest wait for one image before the grab counts as failed", ge=0.001)
    lost_after: int = param(5, "Failed grabs in a row after which the camera counts as lost and is reopened",
                            ge=1)
    reconnect_s: float = param(1.0, "Seconds between attempts to reopen a lost camera", ge=0.01)
    timestamp_hz: float = param(1e9, "Tick rate of the camera's timestamp (1e9 for USB3 Vision; GigE cameras "
                                "report theirs); 0 stamps frames with the host's receipt time", ge=0)
    format: str = param("jpeg", "Encoding of the published frame", choices=("jpeg", "png"))
    jpeg_quality: int = param(90, "JPEG quality", ge=1, le=100)
    frame_id: str = param("camera", "frame_id of the published foxglove.CompressedImage")


def feature_settings(p: MachineVisionParams) -> list[tuple[tuple[str, ...], Any]]:
    """The GenICam features (SFNC names, each with its fallbacks) that the parameters ask for, in the order a
    camera accepts them: pixel format, region of interest, exposure, gain, frame rate, then ``features``."""
    wanted: list[tuple[tuple[str, ...], Any]] = [(("PixelFormat",), p.pixel_format)]
    if p.width or p.height:
        wanted += [(("OffsetX",), 0), (("OffsetY",), 0)]
        wanted += [(("Width",), p.width)] if p.width else []
        wanted += [(("Height",), p.height)] if p.height else []
        wanted += [(("OffsetX",), p.offset_x), (("OffsetY",), p.offset_y)]
    if p.exposure_us:
        wanted += [(("ExposureAuto",), "Off"), (("ExposureTime", "ExposureTimeAbs"), float(p.exposure_us))]
    if p.gain_db >= 0:
        wanted += [(("GainAuto",), "Off"), (("Gain", "GainAbs"), float(p.gain_db))]
    if p.fps:
        wanted += [(("AcquisitionFrameRateEnable",), True),
                   (("AcquisitionFrameRate", "AcquisitionFrameRateAbs"), float(p.fps))]
    return wanted + [((name,), value) for name, value in p.features.items()]


class DeviceClock:
    """Maps a camera's timestamps onto the host's wall clock.

    The offset host - device is estimated as the smallest difference seen over the last ``window`` frames:
    transfer delays only ever add to it, so the minimum is the closest to the exposure, and the sliding
    window follows a slow drift between the two oscillators. A device that reports no timestamp (0, as
    emulators do) gets the host's receipt time.
    """

    def __init__(self, ticks_per_s: float, window: int = 100) -> None:
        self.ticks_per_s = ticks_per_s
        self._offsets: deque[int] = deque(maxlen=window)
        self._last_device_ns: int | None = None

    def stamp(self, device_ticks: int, receipt_ns: int) -> int:
        """The host time (ns) of the frame the camera stamped ``device_ticks``, received at ``receipt_ns``."""
        if self.ticks_per_s <= 0 or device_ticks <= 0:
            return receipt_ns
        device_ns = int(round(device_ticks * 1e9 / self.ticks_per_s))
        if self._last_device_ns is not None and device_ns < self._last_device_ns:
            self._offsets.clear()  # the camera was reset or reopened: its clock started again
        self._last_device_ns = device_ns
        self._offsets.append(receipt_ns - device_ns)
        return device_ns + min(self._offsets)


BAYER_TO_GRAY = {"BayerRG8": cv2.COLOR_BayerRG2GRAY, "BayerBG8": cv2.COLOR_BayerBG2GRAY,
                 "BayerGB8": cv2.COLOR_BayerGB2GRAY, "BayerGR8": cv2.COLOR_BayerGR2GRAY}
BITS = {"Mono10": 10, "Mono12": 12, "Mono16": 16}


def to_gray8(image: np.ndarray, pixel_format: str) -> np.ndarray:
    """A camera image in ``pixel_format`` as 8-bit grayscale, the detector's input (deeper pixels keep their
    top 8 bits, Bayer and colour images are converted)."""
    if pixel_format in BITS:
        return (image.astype(np.uint16) >> (BITS[pixel_format] - 8)).astype(np.uint8)
    if pixel_format in BAYER_TO_GRAY:
        return cv2.cvtColor(image, BAYER_TO_GRAY[pixel_format])
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY if pixel_format == "RGB8" else cv2.COLOR_BGR2GRAY)
    return image


def encode_frame(gray: np.ndarray, fmt: str, quality: int) -> bytes:
    """An 8-bit image as JPEG or PNG bytes."""
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", gray, params)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {gray.shape} image as {fmt}")
    return buf.tobytes()


class CameraUnavailable(Exception):
    """The camera cannot be opened or has gone; the message says which and why, for the log."""


class MachineVisionCamera(Plugin):
    """Base of the machine-vision camera nodes: grab once per tick, publish, survive a lost camera.

    Subclasses implement :meth:`open_device`, :meth:`grab` and :meth:`close_device`; they raise
    :class:`CameraUnavailable` for a camera that is missing or gone.
    """

    kind = "camera"
    outputs = ("frame",)
    default_rate_hz = 10.0

    def __init__(self, params: MachineVisionParams, node: Any) -> None:
        super().__init__(params, node)
        self.clock = DeviceClock(params.timestamp_hz)
        self.opened = False
        self.failures_in_row = 0
        self.frames_published = 0
        self.failed_grabs = 0
        self.reconnects = 0
        self._retry_at = 0.0
        self.device_name = "(not open)"

    # --- what a vendor plugin implements ------------------------------------------------------------------
    def open_device(self) -> str:
        """Open the camera, apply the parameters and start acquisition; return a name for the log."""
        raise NotImplementedError

    def grab(self, timeout_s: float) -> tuple[np.ndarray, int] | None:
        """One image and its device timestamp in ticks (0 if none), or None when none came in time."""
        raise NotImplementedError

    def close_device(self) -> None:
        """Stop acquisition and release the camera; safe to call on a camera that is gone."""
        raise NotImplementedError

    # --- the loop ---------------------------------------------------------------------------------------
    def start(self) -> None:
        try:
            self.device_name = self.open_device()
        except CameraUnavailable as exc:  # a camera missing at start is a start-up error, said plainly
            raise SwarmbusError(f"node {self.node.name}: {exc}.") from None
        self.opened = True
        self.node.log.info("camera %s open", self.device_name)

    def on_tick(self, now_ns: int) -> None:
        if not self.opened and not self._reopen():
            return
        try:
            got = self.grab(self.params.grab_timeout_s)
        except CameraUnavailable as exc:
            self._lose(str(exc))
            return
        if got is None:
            self.failed_grabs += 1
            self.failures_in_row += 1
            if self.failures_in_row == 1:
                self.node.log.warning("camera %s: a grab failed or timed out (%.2f s); no frame this tick",
                                      self.device_name, self.params.grab_timeout_s)
            if self.failures_in_row >= self.params.lost_after:
                self._lose(f"{self.failures_in_row} grabs in a row failed")
            return
        if self.failures_in_row:
            self.node.log.info("camera %s delivers again after %d failed grabs", self.device_name,
                               self.failures_in_row)
            self.failures_in_row = 0
        image, device_ticks = got
        stamp = self.clock.stamp(device_ticks, time.time_ns()) if self._wall_clock() else now_ns
        p = self.params
        self.node.publish("frame", Frame.from_bytes(stamp, encode_frame(to_gray8(image, p.pixel_format), p.format, p.jpeg_quality), p.format,
                                                    p.frame_id))
        self.frames_published += 1

    def _wall_clock(self) -> bool:
        return getattr(self.node, "clock_mode", "wall") == "wall"

    def _lose(self, why: str) -> None:
        self.node.log.error("camera %s lost: %s. No frames reach the detector, which reports the swarm lost, and "
                            "the coil's watchdog turns the field off; reopening every %g s until it answers.",
                            self.device_name, why, self.params.reconnect_s)
        self.close_device()
        self.opened = False
        self.failures_in_row = 0
        self._retry_at = time.monotonic() + self.params.reconnect_s

    def _reopen(self) -> bool:
        if time.monotonic() < self._retry_at:
            return False
        try:
            self.device_name = self.open_device()
        except CameraUnavailable as exc:
            self.node.log.debug("camera still unavailable: %s", exc)
            self._retry_at = time.monotonic() + self.params.reconnect_s
            return False
        self.opened = True
        self.reconnects += 1
        self.node.log.info("camera %s is back (reconnect %d); frames resume", self.device_name, self.reconnects)
        return True

    def close(self) -> None:
        if self.opened:
            self.close_device()
            self.opened = False
