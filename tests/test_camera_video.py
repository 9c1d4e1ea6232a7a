"""The video camera: a video file written from simulator frames, replayed as if live into the blob detector."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from swarmbus_plugins.cameras.video import VideoCamera, frame_due
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.simulator.render import Camera, RenderOptions
from swarmbus_plugins.worlds import world_files

from swarmbus.config.world import load_world_toml
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Swarm, Target
from swarmbus.contract.testing import make_plugin

WORLD = load_world_toml(world_files()["maze-default"])
N = 20
FPS = 10.0


def _truth(k: int) -> tuple[Swarm, list[Target]]:
    swarm = Swarm(stamp_ns=0, x_um=300.0 + 10.0 * k, y_um=300.0, heading_rad=0.2, length_um=200.0)
    return swarm, [Target(id=0, x_um=1500.0, y_um=1500.0 + 2.0 * k, radius_um=104.0)]


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("video") / "run.avi"
    cam = Camera(WORLD, RenderOptions(), seed=0)
    rows, cols = cam.shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (cols, rows), isColor=False)
    assert writer.isOpened()
    for k in range(N):
        writer.write(cam.render(*_truth(k)))
    writer.release()
    return path


def _detect(frames: list, world=WORLD) -> list[Swarm]:
    det, node = make_plugin(BlobDetector, world=world)
    for f in frames:
        det.on_message("frame", f)
    return [m for t, m in node.published if t == "swarm"]


def test_tick_pacing_replays_every_frame_into_the_detector(video: Path) -> None:
    cam, node = make_plugin(VideoCamera, {"source": str(video), "pace": "tick"})
    for k in range(N + 3):
        node.time_ns = k * 100_000_000
        cam.on_tick(node.time_ns)
    frames = [m for t, m in node.published if t == "frame"]
    assert len(frames) == N and node.stop_reason is not None and "ended" in node.stop_reason
    assert [f.stamp_ns for f in frames[:3]] == [0, 100_000_000, 200_000_000] and frames[0].format == "jpeg"
    swarms = _detect(frames)
    for k, s in enumerate(swarms):
        truth, _ = _truth(k)
        assert not s.lost and math.hypot(s.x_um - truth.x_um, s.y_um - truth.y_um) < 5.0
    cam.close()


def test_sim_clock_means_one_frame_per_tick(video: Path) -> None:
    cam, node = make_plugin(VideoCamera, {"source": str(video)})
    node.clock_mode = "sim"  # what the runtime's node exposes
    for k in range(5):
        cam.on_tick(k * 1_000_000_000)  # whatever the step, the next frame
    assert cam.frames_published == 5


def test_clock_pacing_follows_the_files_rate_and_drops_frames_like_a_live_camera(video: Path) -> None:
    cam, node = make_plugin(VideoCamera, {"source": str(video), "pace": "clock"})
    assert cam.fps == pytest.approx(FPS)
    stamps = []
    for k in range(0, 40):  # a 40 Hz tick over a 10 fps file: a new frame every 4th tick
        node.time_ns = k * 25_000_000
        cam.on_tick(node.time_ns)
    frames = [m for t, m in node.published if t == "frame"]
    stamps = [f.stamp_ns for f in frames]
    assert stamps == [k * 100_000_000 for k in range(10)]
    node.published.clear()
    node.time_ns = 1_550_000_000  # a slow consumer came back late: skip to the frame due now (index 15)
    cam.on_tick(node.time_ns)
    (frame,) = [m for t, m in node.published if t == "frame"]
    (swarm,) = _detect([frame])
    assert math.isclose(swarm.x_um, _truth(15)[0].x_um, abs_tol=5.0)


def test_loop_restarts_the_file(video: Path) -> None:
    cam, node = make_plugin(VideoCamera, {"source": str(video), "pace": "tick", "loop": True})
    for k in range(N + 2):
        cam.on_tick(k)
    frames = [m for t, m in node.published if t == "frame"]
    assert len(frames) == N + 2 and node.stop_reason is None
    a, b = _detect([frames[0]]), _detect([frames[N]])
    assert math.isclose(a[0].x_um, b[0].x_um, abs_tol=1e-6)


def test_png_and_colour_frames(video: Path) -> None:
    cam, node = make_plugin(VideoCamera, {"source": str(video), "pace": "tick", "format": "png",
                                          "grayscale": False})
    cam.on_tick(0)
    frame = node.last("frame")
    img = cv2.imdecode(np.frombuffer(frame.image_bytes(), np.uint8), cv2.IMREAD_UNCHANGED)
    assert frame.format == "png" and img is not None and img.shape[:2] == (600, 600)


def test_frame_due() -> None:
    assert [frame_due(k * 25_000_000, 10.0) for k in range(9)] == [0, 0, 0, 0, 1, 1, 1, 1, 2]


def test_missing_source_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(SwarmbusError, match="neither a device index nor an existing video file"):
        make_plugin(VideoCamera, {"source": str(tmp_path / "nope.avi")})
