"""The `pylon` camera through Basler's real SDK, with its camera emulator serving simulator frames from files."""

from __future__ import annotations

import os

os.environ.setdefault("PYLON_CAMEMU", "1")  # before the SDK's transport layers load: one emulated camera

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest

pytest.importorskip("pypylon", reason="the pylon extra is not installed (pip install 'swarmbus[pylon]')")

from swarmbus_plugins.cameras.pylon import PylonCamera  # noqa: E402
from swarmbus_plugins.detectors.blob import BlobDetector  # noqa: E402
from swarmbus_plugins.simulator.render import Camera, RenderOptions  # noqa: E402

from swarmbus.config.world import world_from_dict  # noqa: E402
from swarmbus.contract.errors import SwarmbusError  # noqa: E402
from swarmbus.contract.messages import Swarm, Target  # noqa: E402
from swarmbus.contract.testing import make_plugin  # noqa: E402

#: The paper's camera gives 1024 x 1040 Mono8 here: a 2048 x 2080 um arena at 2 um per pixel.
WORLD = world_from_dict({"size_um": [2048.0, 2080.0], "walls": [{"rect": [900, 0, 1000, 700]}]}, "emu")
UM_PER_PX = 2.0
SWARM = Swarm(stamp_ns=0, x_um=600.0, y_um=1200.0, heading_rad=0.4, length_um=200.0)
TARGET = Target(id=0, x_um=1600.0, y_um=600.0, radius_um=104.0)


def emulator_features(folder: Path) -> dict[str, str]:
    """The emulated camera's features that make it serve the image files in ``folder``."""
    return {"TestImageSelector": "Off", "ImageFileMode": "On", "ImageFilename": str(folder)}


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("emu")
    image = Camera(WORLD, RenderOptions(um_per_px=UM_PER_PX), seed=0).render(SWARM, [TARGET])
    assert image.shape == (1040, 1024)
    cv2.imwrite(str(folder / "frame0.png"), image)
    return folder


def _camera(frames_dir: Path, **params: object) -> tuple[PylonCamera, object]:
    return make_plugin(PylonCamera, {"features": emulator_features(frames_dir), "timestamp_hz": 0.0, **params})


def test_emulated_frames_reach_the_detector_at_the_right_place(frames_dir: Path) -> None:
    cam, node = _camera(frames_dir, pixel_format="Mono8")
    try:
        for _ in range(3):
            cam.on_tick(0)
    finally:
        cam.close()
    frames = [m for t, m in node.published if t == "frame"]
    assert len(frames) == 3 and frames[0].format == "jpeg" and frames[0].frame_id == "camera"
    image = cv2.imdecode(np.frombuffer(frames[0].image_bytes(), np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (1040, 1024)
    det, dnode = make_plugin(BlobDetector, {"um_per_px": UM_PER_PX}, world=WORLD)
    det.on_message("frame", frames[-1])
    swarm = dnode.last("swarm")
    assert not swarm.lost
    assert abs(swarm.x_um - SWARM.x_um) < 10 and abs(swarm.y_um - SWARM.y_um) < 10
    assert abs(swarm.length_um - SWARM.length_um) < 30


def test_region_of_interest_and_features_are_applied(frames_dir: Path) -> None:
    cam, node = _camera(frames_dir, width=512, height=400, offset_x=64, offset_y=32)
    try:
        cam.on_tick(0)
        assert cam.camera.Width.GetValue() == 512 and cam.camera.OffsetY.GetValue() == 32
    finally:
        cam.close()
    image = cv2.imdecode(np.frombuffer(node.last("frame").image_bytes(), np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (400, 512)


def test_failed_grabs_are_survived_and_frames_resume(frames_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The SDK's emulator fails buffers on demand, as a camera with a bad cable does."""
    cam, node = _camera(frames_dir, lost_after=3, reconnect_s=0.01, grab_timeout_s=0.2)
    caplog.set_level(logging.INFO)
    try:
        cam.on_tick(0)
        cam.camera.ForceFailedBufferCount.SetValue(2)
        cam.camera.ForceFailedBuffer.Execute()
        for _ in range(12):
            cam.on_tick(0)
    finally:
        cam.close()
    assert cam.failed_grabs >= 2
    assert len([1 for t, _ in node.published if t == "frame"]) >= 8  # the rest came through
    assert "a grab failed" in caplog.text and "delivers again" in caplog.text


def test_a_camera_that_vanishes_is_reopened(frames_dir: Path, caplog: pytest.LogCaptureFixture) -> None:
    cam, node = _camera(frames_dir, reconnect_s=0.01)
    caplog.set_level(logging.INFO)
    try:
        cam.on_tick(0)
        cam.camera.DestroyDevice()  # the device object goes away under the plugin, as on an unplug
        import time

        for _ in range(20):
            cam.on_tick(0)
            time.sleep(0.01)
    finally:
        cam.close()
    assert "lost" in caplog.text and cam.reconnects >= 1 and "is back" in caplog.text
    assert node.published[-1][0] == "frame"


def test_a_missing_camera_is_a_clear_start_error() -> None:
    with pytest.raises(SwarmbusError, match="no Basler camera with serial 12345678 found"):
        make_plugin(PylonCamera, {"serial": "12345678"})


RIG = """
rig = "pylonbus"
seed = 1
[clock]
mode = "wall"
[world]
file = "world.toml"
[nodes.camera]
plugin = "pylon"
rate_hz = 10.0
[nodes.camera.params]
timestamp_hz = 0.0
[nodes.camera.params.features]
TestImageSelector = "Off"
ImageFileMode = "On"
ImageFilename = "{frames}"
[nodes.detector]
plugin = "blob"
rate_hz = 5.0
[nodes.detector.params]
um_per_px = 2.0
frame_timeout_s = 0.5
[nodes.route]
plugin = "fixed_path"
[nodes.route.params]
shape = "points"
points_um = [[600.0, 1200.0], [1500.0, 1500.0]]
[nodes.controller]
plugin = "sm"
[nodes.coil]
plugin = "coil"
rate_hz = 50.0
[nodes.coil.params]
watchdog_s = 0.3
"""


@pytest.mark.slow
def test_a_stalled_camera_gets_the_swarm_lost_and_the_field_off_until_it_resumes(frames_dir: Path, tmp_path: Path,
                                                                              port: int) -> None:
    """Over a real bus: emulated camera, blob detector, sliding-mode controller and coil (dry run). The camera
    process is frozen for 3 s mid-run, as a camera whose cable is pulled; then it runs on."""
    import signal
    import subprocess
    import time

    from conftest import SWARMBUS

    from swarmbus.record.mcap_file import read_recording

    (tmp_path / "world.toml").write_text('size_um = [2048.0, 2080.0]\n[[walls]]\nrect = [900, 0, 1000, 700]\n')
    profile = tmp_path / "rig.toml"
    profile.write_text(RIG.format(frames=frames_dir))
    record = tmp_path / "run.mcap"
    env = {**os.environ, "PYLON_CAMEMU": "1"}
    host = subprocess.Popen([SWARMBUS, "up", str(profile), "--duration", "14", "--record", str(record), "--port",
                             str(port)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        camera_pid = None
        while camera_pid is None and time.monotonic() < deadline and host.poll() is None:
            found = subprocess.run(["pgrep", "-P", str(host.pid), "-x", "sb:camera"], capture_output=True, text=True)
            camera_pid = int(found.stdout.split()[0]) if found.stdout.strip() else None
            time.sleep(0.2)
        assert camera_pid is not None, "the camera node never started"
        time.sleep(5.0)  # the rig runs: frames, detections, commands, field on
        os.kill(camera_pid, signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(camera_pid, signal.SIGCONT)
        out, _ = host.communicate(timeout=60)
    finally:
        if host.poll() is None:
            host.kill()
    assert host.returncode == 0, out
    rec = read_recording(record)
    frames = sorted(m.data["wall_ns"] for m in rec.topic("frame"))
    gaps = [(a, b) for a, b in zip(frames, frames[1:], strict=False) if b - a > 2e9]
    assert len(gaps) == 1, "the camera's silence shows as one gap in the frames"
    last_frame, first_back = gaps[0]
    lost = [m for m in rec.topic("swarm") if m.data["lost"] and last_frame < m.data["wall_ns"] < first_back]
    assert lost and lost[0].data["wall_ns"] - last_frame < 0.5e9 + 1.0e9  # frame_timeout_s + a scheduling margin
    coil = rec.topic("coil")
    on_before = [m for m in coil if m.data["enabled"] and any(m.data["currents_A"]) and m.data["wall_ns"] < last_frame]
    assert on_before, "the field was on while the camera delivered"
    silent = [m for m in coil if last_frame + 1.5e9 < m.data["wall_ns"] < first_back]
    assert silent and all(not m.data["enabled"] and m.data["currents_A"] == [0.0, 0.0, 0.0] for m in silent)
    assert any(m.data["enabled"] and any(m.data["currents_A"]) for m in coil if m.data["wall_ns"] > first_back + 1e9), \
        "the loop resumed when the camera came back"


def test_device_clock_maps_camera_stamps_onto_the_host_clock() -> None:
    """Exposures every 100 ms; the camera counts from its power-up, the host receives 2-12 ms later."""
    from swarmbus_plugins.cameras.machine_vision import DeviceClock

    rng = np.random.default_rng(3)
    clock = DeviceClock(1e9)
    host_epoch, device_epoch = 1_700_000_000_000_000_000, 42_000_000
    errors = []
    for k in range(200):
        exposure = k * 100_000_000
        delay = int(rng.uniform(2e6, 12e6))
        stamp = clock.stamp(device_epoch + exposure, host_epoch + exposure + delay)
        errors.append(stamp - (host_epoch + exposure))
    assert min(errors[20:]) >= 0 and max(errors[20:]) < 2.5e6  # within the smallest delay seen, not the jitter
    # A camera reopened starts its clock again; the mapping follows at once.
    assert abs(clock.stamp(5, host_epoch + 30_000_000_000) - (host_epoch + 30_000_000_000)) < 1e3
    assert DeviceClock(0).stamp(123, 456) == 456 and DeviceClock(1e9).stamp(0, 789) == 789
