"""The blob detector's windowed search: between whole-frame searches it analyses windows around the last
detections, which must change the cost only, never the detections, and must stay deterministic."""

from __future__ import annotations

import math

import pytest
from swarmbus_plugins.detectors import blob
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.simulator.node import target_message
from swarmbus_plugins.simulator.physics import Drive, Setup, Simulation
from swarmbus_plugins.simulator.render import Camera, RenderOptions, encode_frame
from swarmbus_plugins.worlds import world_files

from swarmbus.config.world import load_world_toml
from swarmbus.contract.messages import Frame, Swarm, Target
from swarmbus.contract.testing import make_plugin

WORLD = load_world_toml(world_files()["maze-default"])
STEP_NS = 100_000_000
_analyse = blob.analyse


def _run_frames(n: int, seed: int = 0) -> list[tuple[Frame, Swarm, list[Target]]]:
    """Frames of a simulated run at 10 fps: the swarm wandering, three targets bouncing, with their truth."""
    sim = Simulation(WORLD, setup=Setup(n_targets=3), seed=seed)
    cam = Camera(WORLD, RenderOptions(), seed=seed)
    out = []
    for k in range(n):
        sim.set_drive(Drive(math.sin(k / 30.0) * math.pi, 1.0, True))
        sim.advance(k * STEP_NS)
        s = sim.swarm
        swarm = Swarm(stamp_ns=k * STEP_NS, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad,
                      length_um=sim.model.length_um)
        targets = [target_message(t) for t in sim.targets]
        out.append((Frame.from_bytes(k * STEP_NS, encode_frame(cam.render(swarm, targets)), "jpeg"), swarm, targets))
    return out


def _detect(frames: list[Frame], params: dict) -> list[tuple[Swarm, list[Target]]]:
    plugin, node = make_plugin(BlobDetector, {"walls": "world", **params}, world=WORLD)
    out = []
    for f in frames:
        plugin.on_message("frame", f)
        out.append((node.last("swarm"), node.last("targets").targets))
    return out


@pytest.fixture(scope="module")
def run() -> list[tuple[Frame, Swarm, list[Target]]]:
    return _run_frames(80)


def test_windows_give_the_whole_frame_detections(run, monkeypatch) -> None:
    frames = [f for f, _, _ in run]
    whole = _detect(frames, {"search_every": 1})
    searches = []

    def counted(*args, **kwargs):
        searches.append(1)
        return _analyse(*args, **kwargs)

    monkeypatch.setattr(blob, "analyse", counted)
    windowed = _detect(frames, {})
    assert len(searches) <= 80 // 10 + 4  # whole-frame searches are the exception
    for (sw, tw), (sf, tf), (_, truth, targets) in zip(windowed, whole, run, strict=True):
        assert not sw.lost and not sf.lost
        assert math.hypot(sw.x_um - sf.x_um, sw.y_um - sf.y_um) < 1.0
        assert abs(math.remainder(sw.heading_rad - sf.heading_rad, 2 * math.pi)) < math.radians(0.5)
        assert abs(sw.length_um / sf.length_um - 1) < 0.01
        assert math.hypot(sw.x_um - truth.x_um, sw.y_um - truth.y_um) < 10.0
        assert [t.id for t in tw] == [t.id for t in tf] and len(tw) == len(targets)
        for a, b in zip(tw, tf, strict=True):
            assert a.active == b.active and math.hypot(a.x_um - b.x_um, a.y_um - b.y_um) < 1.0
            assert abs(a.radius_um - b.radius_um) < 1.0


def test_same_frames_same_detections(run) -> None:
    frames = [f for f, _, _ in run[:40]]
    assert _detect(frames, {}) == _detect(frames, {})


def test_a_swarm_that_jumps_out_of_its_window_is_found_at_once(run) -> None:
    """A swarm far from its last position (a jump, a new rig) falls back to the whole frame in the same frame."""
    cam = Camera(WORLD, RenderOptions(), seed=7)
    plugin, node = make_plugin(BlobDetector, world=WORLD)
    for k, x in enumerate((300.0, 305.0, 1500.0, 1505.0, 2700.0)):
        swarm = Swarm(stamp_ns=k * STEP_NS, x_um=x, y_um=300.0, heading_rad=0.0, length_um=200.0)
        plugin.on_message("frame", Frame.from_bytes(k * STEP_NS, encode_frame(cam.render(swarm, [])), "jpeg"))
        det = node.last("swarm")
        assert not det.lost and math.hypot(det.x_um - x, det.y_um - 300.0) < 5.0


def test_a_new_target_appears_by_the_next_whole_frame_search() -> None:
    cam = Camera(WORLD, RenderOptions(), seed=8)
    plugin, node = make_plugin(BlobDetector, {"search_every": 5}, world=WORLD)
    swarm = Swarm(stamp_ns=0, x_um=300.0, y_um=300.0, heading_rad=0.0, length_um=200.0)
    target = Target(id=0, x_um=1500.0, y_um=1500.0, radius_um=104.0)
    seen = []
    for k in range(8):
        plugin.on_message("frame", Frame.from_bytes(k * STEP_NS, encode_frame(
            cam.render(swarm, [target] if k >= 2 else [])), "jpeg"))
        seen.append(len(node.last("targets").targets))
    assert seen[:2] == [0, 0] and seen[5:] == [1, 1, 1]
