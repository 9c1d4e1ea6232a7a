"""The `genicam` camera, tested at the GenTL producer boundary.

No GenTL producer can exist on this machine: producers ship with camera vendors' SDKs (FLIR's Spinnaker,
Allied Vision's Vimba, ...) and the pylon wheel carries none. So harvesters' ``Harvester`` is replaced here,
and only it: the plugin's own code (settings by GenICam name, timestamps, the grab loop, unplug and return)
runs as on a rig. The `pylon` plugin is tested against Basler's real SDK and its camera emulator.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("harvesters", reason="the genicam extra is not installed (pip install 'swarmbus[genicam]')")

from swarmbus_plugins.cameras import genicam  # noqa: E402

from swarmbus.contract.errors import SwarmbusError  # noqa: E402
from swarmbus.contract.testing import make_plugin  # noqa: E402


@dataclass
class Feature:
    value: Any = None


@dataclass
class Component:
    data: np.ndarray
    width: int
    height: int
    num_components_per_pixel: int = 1


class Buffer:
    def __init__(self, image: np.ndarray, timestamp_ns: int) -> None:
        self.payload = type("Payload", (), {"components": [Component(image.ravel(), image.shape[1], image.shape[0])]})
        self.timestamp_ns = timestamp_ns

    def __enter__(self) -> Buffer:
        return self

    def __exit__(self, *exc: object) -> None:
        pass


@dataclass
class Acquirer:
    """The producer's side of one camera: its node map, and frames 10 ms apart on the camera's clock."""

    node_map: Any = field(default_factory=lambda: type("NodeMap", (), {})())
    unplugged: bool = False

    def __post_init__(self) -> None:
        for name in ("PixelFormat", "OffsetX", "OffsetY", "Width", "Height", "ExposureAuto", "ExposureTime",
                     "GainAuto", "Gain", "AcquisitionFrameRateEnable", "AcquisitionFrameRate", "ReverseX"):
            setattr(self.node_map, name, Feature())
        self.remote_device = type("Remote", (), {"node_map": self.node_map})()

    def start(self) -> None: ...
    def stop(self) -> None: ...
    def destroy(self) -> None: ...

    def try_fetch(self, timeout: float) -> Buffer | None:
        if self.unplugged:
            raise OSError("GenTL: GC_ERR_IO, the device is gone")
        # The camera's own clock: it counts from its power-up, at the host clock's rate.
        return Buffer(np.full((48, 64), 90, np.uint8), time.monotonic_ns())


class Harvester:
    """harvesters.core.Harvester as a GenTL producer would back it: one FLIR camera."""

    made: list[Acquirer] = []

    def __init__(self) -> None:
        self.files: list[str] = []
        self.device_info_list = [type("Info", (), {"model": "Blackfly S", "serial_number": "20123456"})()]

    def add_file(self, path: str) -> None:
        self.files.append(path)

    def update(self) -> None: ...

    def create(self, index: int) -> Acquirer:
        Harvester.made.append(Acquirer())
        return Harvester.made[-1]

    def reset(self) -> None: ...


@pytest.fixture
def producer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    cti = tmp_path / "FLIR_GenTL.cti"
    cti.write_bytes(b"\x7fELF")
    import harvesters.core

    monkeypatch.setattr(harvesters.core, "Harvester", Harvester)
    Harvester.made.clear()
    return cti


def test_settings_reach_the_camera_by_their_genicam_names(producer: Path) -> None:
    cam, node = make_plugin(genicam.GenICamCamera, {"cti": str(producer), "exposure_us": 8000.0, "gain_db": 3.0,
                                                    "fps": 10.0, "width": 64, "height": 48, "offset_x": 16,
                                                    "features": {"ReverseX": True}})
    nm = Harvester.made[-1].node_map
    assert (nm.ExposureTime.value, nm.ExposureAuto.value, nm.Gain.value, nm.AcquisitionFrameRate.value) == \
        (8000.0, "Off", 3.0, 10.0)
    assert (nm.Width.value, nm.Height.value, nm.OffsetX.value, nm.ReverseX.value) == (64, 48, 16, True)
    for _ in range(3):
        before = time.time_ns()
        cam.on_tick(0)
        # Stamped on the host's wall clock from the camera's own clock, which counts from its power-up.
        assert before - 50_000_000 < node.last("frame").stamp_ns <= time.time_ns()
    assert [t for t, _ in node.published].count("frame") == 3


def test_an_unplugged_camera_is_reported_and_reopened(producer: Path, caplog: pytest.LogCaptureFixture) -> None:
    cam, node = make_plugin(genicam.GenICamCamera, {"cti": str(producer), "reconnect_s": 0.01})
    caplog.set_level(logging.INFO)
    cam.on_tick(0)
    Harvester.made[-1].unplugged = True
    cam.on_tick(0)
    assert not cam.opened and "lost: harvesters reported: GenTL: GC_ERR_IO" in caplog.text
    time.sleep(0.02)
    cam.on_tick(0)  # reopens (a new acquirer, as after plugging back) and grabs at once
    cam.on_tick(0)
    assert cam.reconnects == 1 and "is back" in caplog.text
    assert [t for t, _ in node.published].count("frame") == 3  # before, and the two after the return


def test_a_missing_producer_or_sdk_says_what_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GENICAM_GENTL64_PATH", raising=False)
    with pytest.raises(SwarmbusError, match="no GenTL producer given"):
        make_plugin(genicam.GenICamCamera, {})
    with pytest.raises(SwarmbusError, match="no GenTL producer at"):
        make_plugin(genicam.GenICamCamera, {"cti": str(tmp_path / "nope.cti")})
    monkeypatch.setitem(sys.modules, "harvesters.core", None)
    with pytest.raises(SwarmbusError, match=r"pip install 'swarmbus\[genicam\]'"):
        make_plugin(genicam.GenICamCamera, {"cti": str(tmp_path / "nope.cti")})
    from swarmbus_plugins.cameras.pylon import PylonCamera

    monkeypatch.setitem(sys.modules, "pypylon", None)
    with pytest.raises(SwarmbusError, match=r"pip install 'swarmbus\[pylon\]'"):
        make_plugin(PylonCamera, {})
