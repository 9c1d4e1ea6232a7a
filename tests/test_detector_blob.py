"""The blob detector against the simulator's rendered frames and truth; the truth detector; calibration."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.detectors.calibration import Calibration
from swarmbus_plugins.detectors.tracking import resolve_heading
from swarmbus_plugins.detectors.truth import TruthDetector
from swarmbus_plugins.simulator.render import Camera, RenderOptions, encode_frame
from swarmbus_plugins.worlds import world_files

from swarmbus.config.world import load_world_toml
from swarmbus.contract.messages import Frame, Swarm, Target, Truth
from swarmbus.contract.testing import make_plugin

WORLD = load_world_toml(world_files()["maze-default"])
STEP_NS = 100_000_000


def _free(rng: np.random.Generator, clearance_um: float) -> np.ndarray:
    raster = WORLD.raster(5.0)
    while True:
        p = rng.uniform(0, 3000, 2)
        if raster.clearance_at(p) > clearance_um:
            return p


def _scene(n_frames: int, seed: int) -> list[tuple[Swarm, list[Target]]]:
    """Swarms at random free poses; two targets moving to and fro at 1.6 um per frame and a tracked one at rest."""
    rng = np.random.default_rng(seed)
    starts = []
    while len(starts) < 3:
        q = _free(rng, 140)
        if all(np.hypot(*(q - s)) > 300 for s in starts):
            starts.append(q)
    vel = [rng.normal(size=2) for _ in starts]
    vel = [1.6 * v / np.linalg.norm(v) * (i != 2) for i, v in enumerate(vel)]
    out = []
    for k in range(n_frames):
        tri = k % 40 if k % 40 < 20 else 40 - k % 40
        targets = [Target(id=i, x_um=float(s[0] + v[0] * tri), y_um=float(s[1] + v[1] * tri),
                          radius_um=104.0, active=i != 2) for i, (s, v) in enumerate(zip(starts, vel, strict=True))]
        while True:
            p = _free(rng, 110)
            if all(math.hypot(p[0] - t.x_um, p[1] - t.y_um) > 104 + 130 + 20 for t in targets):
                break
        swarm = Swarm(stamp_ns=k * STEP_NS, x_um=float(p[0]), y_um=float(p[1]),
                      heading_rad=float(rng.uniform(-math.pi, math.pi)), length_um=float(rng.uniform(180, 230)))
        out.append((swarm, targets))
    return out


def _frame(cam: Camera, swarm: Swarm | None, targets: list[Target], stamp_ns: int) -> Frame:
    """A rendered frame as the simulator node publishes it: its id is sim/(step + 1)."""
    frame = Frame.from_bytes(stamp_ns, encode_frame(cam.render(swarm, targets)), "jpeg")
    frame.source, frame.seq = "sim", stamp_ns // STEP_NS + 1
    return frame


def _evaluate(options: RenderOptions, n_frames: int, seed: int = 3) -> dict[str, float]:
    cam = Camera(WORLD, options, seed=seed)
    plugin, node = make_plugin(BlobDetector, world=WORLD)
    centre, length, heading = [], [], []
    false_targets = missed = 0
    ids: dict[int, set[int]] = {}
    for k, (swarm, targets) in enumerate(_scene(n_frames, seed)):
        plugin.on_message("frame", _frame(cam, swarm, targets, k * STEP_NS))
        det = node.last("swarm")
        assert not det.lost
        centre.append(math.hypot(det.x_um - swarm.x_um, det.y_um - swarm.y_um))
        length.append(abs(det.length_um / swarm.length_um - 1.0))
        heading.append(abs(math.remainder(det.heading_rad - swarm.heading_rad, math.pi)))
        seen = node.last("targets").targets
        for t in seen:
            d = [math.hypot(t.x_um - g.x_um, t.y_um - g.y_um) for g in targets]
            j = int(np.argmin(d))
            if d[j] > 20 or t.active != targets[j].active:
                false_targets += 1
            else:
                ids.setdefault(targets[j].id, set()).add(t.id)
        missed += len(targets) - len(seen)
    return {"centre_med": float(np.median(centre)), "length_med": float(np.median(length)),
            "heading_med_deg": math.degrees(float(np.median(heading))), "false": false_targets, "missed": missed,
            "max_ids_per_target": max(len(v) for v in ids.values()), "tracked": len(ids)}


def test_detector_meets_its_targets_on_default_simulator_frames() -> None:
    r = _evaluate(RenderOptions(), 300)
    assert r["centre_med"] <= 5.0
    assert r["length_med"] <= 0.10
    assert r["heading_med_deg"] <= 5.0
    assert r["false"] == 0 and r["missed"] == 0
    assert r["tracked"] == 3 and r["max_ids_per_target"] == 1  # ids stay stable frame to frame


@pytest.mark.parametrize("options", [
    RenderOptions(blur_px=2.0, noise_std=6.0, illumination=0.4),
    RenderOptions(blur_px=0.0, noise_std=0.0, illumination=0.0),
    RenderOptions(um_per_px=3000 / 1024),
    RenderOptions(um_per_px=8.0, noise_std=4.0),
], ids=["blur-noise-dim", "sharp-flat", "1024px", "coarse"])
def test_detector_under_the_simulators_image_options(options: RenderOptions) -> None:
    r = _evaluate(options, 60)
    assert r["centre_med"] <= 5.0 and r["length_med"] <= 0.10 and r["heading_med_deg"] <= 5.0
    assert r["false"] == 0
    assert r["missed"] <= 0.05 * 3 * 60


def test_lost_is_explicit_and_recovers() -> None:
    cam = Camera(WORLD, RenderOptions(), seed=1)
    plugin, node = make_plugin(BlobDetector, world=WORLD)
    swarm = Swarm(stamp_ns=0, x_um=300.0, y_um=300.0, heading_rad=0.3, length_um=200.0)
    plugin.on_message("frame", _frame(cam, swarm, [], 0))
    assert not node.last("swarm").lost
    plugin.on_message("frame", _frame(cam, None, [], STEP_NS))
    lost = node.last("swarm")
    assert lost.lost and lost.confidence == 0.0 and lost.stamp_ns == STEP_NS
    assert lost.parents == node.last("targets").parents == ["sim/2"]  # both computed from the second frame
    plugin.on_message("frame", _frame(cam, swarm, [], 2 * STEP_NS))
    assert not node.last("swarm").lost and node.last("swarm").confidence > 0.9


def test_swarm_over_a_target_keeps_both_and_the_target_id() -> None:
    cam = Camera(WORLD, RenderOptions(), seed=2)
    plugin, node = make_plugin(BlobDetector, world=WORLD)
    target = Target(id=0, x_um=900.0, y_um=900.0, radius_um=104.0)
    ids = set()
    for k, x in enumerate(np.linspace(650.0, 900.0, 12)):
        swarm = Swarm(stamp_ns=0, x_um=float(x), y_um=900.0, heading_rad=0.0, length_um=200.0)
        plugin.on_message("frame", _frame(cam, swarm, [target], k * STEP_NS))
        det = node.last("swarm")
        assert not det.lost and math.hypot(det.x_um - x, det.y_um - 900.0) < 10.0
        seen = node.last("targets").targets
        assert len(seen) == 1 and math.hypot(seen[0].x_um - 900.0, seen[0].y_um - 900.0) < 10.0
        ids.add(seen[0].id)
    assert ids == {0}


def test_tracked_target_turns_inactive_and_keeps_its_id() -> None:
    cam = Camera(WORLD, RenderOptions(), seed=2)
    plugin, node = make_plugin(BlobDetector, world=WORLD)
    swarm = Swarm(stamp_ns=0, x_um=300.0, y_um=300.0, heading_rad=0.0, length_um=200.0)
    t = Target(id=5, x_um=1500.0, y_um=1500.0, radius_um=104.0)
    plugin.on_message("frame", _frame(cam, swarm, [t], 0))
    first = node.last("targets").targets
    t.active = False
    plugin.on_message("frame", _frame(cam, swarm, [t], STEP_NS))
    second = node.last("targets").targets
    assert [x.active for x in first] == [True] and [x.active for x in second] == [False]
    assert first[0].id == second[0].id and abs(second[0].radius_um - 104.0) < 8.0


def test_walls_from_the_world_or_a_reference_frame(tmp_path) -> None:
    cam = Camera(WORLD, RenderOptions(noise_std=0.0), seed=4)
    ref = tmp_path / "empty.png"
    cv2.imwrite(str(ref), cam.render(None, []))
    swarm = Swarm(stamp_ns=0, x_um=1500.0, y_um=1500.0, heading_rad=1.0, length_um=200.0)
    target = Target(id=0, x_um=2700.0, y_um=2700.0, radius_um=104.0)
    for params in ({"walls": "world"}, {"walls": "reference", "reference_image": str(ref)}):
        plugin, node = make_plugin(BlobDetector, params, world=WORLD)
        plugin.on_message("frame", _frame(cam, swarm, [target], 0))
        mask = plugin._exclude
        assert mask is not None and 0.05 < (mask > 0).mean() < 0.5  # walls, not the whole frame
        det = node.last("swarm")
        assert not det.lost and math.hypot(det.x_um - 1500.0, det.y_um - 1500.0) < 5.0
        assert len(node.last("targets").targets) == 1


def test_calibration_flip_and_origin() -> None:
    cam = Camera(WORLD, RenderOptions(), seed=5)
    swarm = Swarm(stamp_ns=0, x_um=800.0, y_um=2300.0, heading_rad=0.5, length_um=200.0)
    img = cam.render(swarm, [])
    plugin, node = make_plugin(BlobDetector, {"flip": "x", "origin_um": [100.0, -50.0]}, world=WORLD)
    plugin.on_message("frame", Frame.from_bytes(0, encode_frame(cv2.flip(img, 1)), "jpeg"))
    det = node.last("swarm")
    assert math.hypot(det.x_um - 900.0, det.y_um - 2250.0) < 5.0
    assert abs(math.remainder(det.heading_rad - 0.5, math.pi)) < math.radians(3)


@settings(max_examples=100, deadline=None)
@given(x=st.floats(0, 3000), y=st.floats(0, 3000), flip=st.sampled_from(["none", "x", "y", "xy"]),
       a=st.floats(-math.pi, math.pi))
def test_calibration_round_trips(x: float, y: float, flip: str, a: float) -> None:
    cal = Calibration(2.5, (1200, 1000), (10.0, -20.0), flip)
    c, r = cal.to_px(x, y)
    xx, yy = cal.to_um(c, r)
    assert math.isclose(float(xx), x, abs_tol=1e-9) and math.isclose(float(yy), y, abs_tol=1e-9)
    assert abs(math.remainder(cal.angle_to_world(cal.angle_to_image(a)) - a, 2 * math.pi)) < 1e-9


def test_frame_convention_pixel_centres() -> None:
    cal = Calibration(5.0, (600, 600))
    x, y = cal.to_um(0, 0)
    assert (float(x), float(y)) == (2.5, 2997.5)


def test_heading_modes() -> None:
    assert math.isclose(resolve_heading(3.0, None, "axis"), 3.0 - math.pi)
    assert math.isclose(resolve_heading(3.0 - math.pi, 2.9, "continuous"), 3.0)
    assert math.isclose(resolve_heading(0.2, 0.1, "continuous"), 0.2)
    assert math.isclose(resolve_heading(0.2, 0.1, "axis"), 0.2)


def test_truth_detector_passes_the_truth_through() -> None:
    plugin, node = make_plugin(TruthDetector)
    truth = Truth(stamp_ns=7, source="sim", seq=3,
                  swarm=Swarm(stamp_ns=7, x_um=1.0, y_um=2.0, heading_rad=0.3, length_um=200.0, confidence=1.0),
                  targets=[Target(id=1, x_um=5.0, y_um=6.0, radius_um=104.0, active=False)])
    plugin.on_message("truth", truth)
    swarm, targets = node.last("swarm"), node.last("targets")
    assert (swarm.x_um, swarm.y_um, swarm.heading_rad, swarm.length_um, swarm.lost) == (1.0, 2.0, 0.3, 200.0, False)
    assert swarm.stamp_ns == 7 and swarm.parents == ["sim/3"] and targets.parents == ["sim/3"]
    assert targets.targets == truth.targets and targets.targets[0] is not truth.targets[0]
