"""The scene tool's camera model, image annotations and motion figures land where the camera sees things.

Frames are rendered by the simulator's camera (real OpenCV), annotated by the scene tool, and the drawn
geometry is checked against the pixels: a viewer that lays the annotations or the calibrated 3D scene over
the image shows the swarm's outline around the dark ribbon and each target's circle on its disc.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Point, Polygon
from swarmbus_plugins.detectors.calibration import Calibration
from swarmbus_plugins.scene import Scene
from swarmbus_plugins.scene.annotations import buffer_pieces_um, buffer_rings_um, swarm_outline_um
from swarmbus_plugins.scene.camera import CameraModel, project
from swarmbus_plugins.scene.motion import SpeedWindow, distance_to_polyline
from swarmbus_plugins.simulator.render import RenderOptions, encode_frame, render_frame

from swarmbus.config.registry import registry
from swarmbus.contract.messages import Frame, SelectedPath, Swarm, Target, Targets, encode
from swarmbus.contract.testing import make_plugin


def test_calibration_projects_the_maze_where_the_annotations_and_the_detector_put_it():
    model = CameraModel(5.0, (480, 640), origin_um=(100.0, -50.0))
    detector = Calibration(5.0, (480, 640), origin_um=(100.0, -50.0))
    rng = np.random.default_rng(3)
    xy_um = rng.uniform([100, -50], [3300, 2350], size=(50, 2))
    corner = model.points(xy_um)  # annotation pixels: from the top-left corner of the top-left pixel
    centre = project(model, np.column_stack([xy_um / 1000.0, np.zeros(len(xy_um))]))  # pose + P, as a viewer
    col, row = detector.to_px(xy_um[:, 0], xy_um[:, 1])
    np.testing.assert_allclose(centre, corner - 0.5, atol=1e-9)
    np.testing.assert_allclose(centre, np.column_stack([col, row]), atol=1e-9)
    k, _, p = model.intrinsics()
    assert k[0] == k[4] == pytest.approx(100.0 * 1000 / 5.0) and p[2] == k[2] == pytest.approx(319.5)


def _scene_with_frame():
    world = registry().worlds["maze-default"]()
    swarm = Swarm(stamp_ns=500_000_000, x_um=700.0, y_um=1500.0, heading_rad=0.6, length_um=200.0, confidence=1)
    targets = [Target(id=4, x_um=2000.0, y_um=800.0, radius_um=104.0),
               Target(id=5, x_um=2600.0, y_um=2200.0, radius_um=104.0, active=False)]
    image = render_frame(world, swarm, targets, RenderOptions(noise_std=0.0), seed=1)
    without_swarm = render_frame(world, None, targets, RenderOptions(noise_std=0.0), seed=1)
    frame = Frame.from_bytes(500_000_000, encode_frame(image, "jpeg", 90), "jpeg")
    scene, node = make_plugin(Scene, world=world)
    scene.on_message("frame", frame)
    scene.on_message("swarm", swarm)
    scene.on_message("targets", Targets(stamp_ns=500_000_000, targets=targets))
    scene.on_message("path", SelectedPath(stamp_ns=500_000_000, target_id=4, length_um=1500.0,
                                          points_um=[(700.0, 1500.0), (1200.0, 1100.0), (2000.0, 800.0)]))
    scene.on_tick(600_000_000)
    return image, node, swarm, targets, without_swarm


def test_annotations_outline_the_swarm_and_circle_the_targets_on_the_rendered_frame():
    image, node, swarm, targets, without_swarm = _scene_with_frame()
    notes = json.loads(encode(node.last("annotations")))
    assert notes["circles"][0]["timestamp"] == {"sec": 0, "nsec": 500_000_000}  # the frame's, for the image panel
    background = float(np.median(image))
    for circle, target in zip(notes["circles"], targets, strict=True):
        u, v = circle["position"]["x"] - 0.5, circle["position"]["y"] - 0.5
        r_px = circle["diameter"] / 2
        assert r_px == pytest.approx(target.radius_um / 5.0)
        rim = [image[int(round(v + r_px * 0.94 * math.sin(a))), int(round(u + r_px * 0.94 * math.cos(a)))]
               for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
        assert np.median(rim) < background - 25  # the drawn circle lies on the target's dark rim
    assert notes["circles"][0]["outline_color"] != notes["circles"][1]["outline_color"]  # active vs tracked
    assert [t["text"] for t in notes["texts"]] == ["4 (next)", "5"]
    outline = next(p for p in notes["points"] if p["type"] == 2 and len(p["points"]) == 4)
    quad = Polygon([(q["x"] - 0.5, q["y"] - 0.5) for q in outline["points"]])
    ribbon = without_swarm.astype(int) - image.astype(int) > 60  # the pixels the swarm darkens
    inside = [quad.buffer(2).contains(Point(c, r)) for r, c in zip(*np.nonzero(ribbon), strict=True)]
    assert len(inside) > 200 and np.mean(inside) > 0.98  # the outline encloses the ribbon
    assert quad.area < 1.6 * len(inside)  # and fits it snugly
    selected = max(notes["points"], key=lambda p: p["thickness"])
    assert selected["type"] == 3 and len(selected["points"]) == 3
    calibration = json.loads(encode(node.last("calibration")))
    assert (calibration["height"], calibration["width"]) == image.shape
    tf = json.loads(encode(node.last("tf")))["transforms"][0]
    assert tf["parent_frame_id"] == "maze_mm" and tf["child_frame_id"] == "camera"
    assert tf["rotation"] == {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}


def test_motion_reports_distance_to_the_selected_path_and_windowed_speed():
    _, node, swarm, _, _ = _scene_with_frame()
    motion = node.last("motion")
    assert motion.distance_error_um == pytest.approx(0.0, abs=1e-9)  # the path starts at the swarm
    assert distance_to_polyline(np.array([[0, 0], [100, 0]]), 50, 30) == pytest.approx(30)
    assert distance_to_polyline(np.array([[0, 0], [100, 0]]), 130, 40) == pytest.approx(50)
    window = SpeedWindow(1.0)
    speeds = [window.add(int(i * 1e8), 20.0 * i * 0.1, 0.0) for i in range(30)]  # 20 um/s along x
    assert speeds[0] == 0.0 and speeds[-1] == pytest.approx(20.0)


def test_buffer_rings_keep_sigma_h_from_every_wall():
    walls = [np.array([[0, 0], [100, 0], [100, 50], [0, 50]]), np.array([[300, 0], [400, 0], [400, 50], [300, 50]])]
    rings = buffer_rings_um(walls, 30.0)
    assert len(rings) == 2
    for ring in rings:
        d = min(Polygon(w).exterior.distance(Point(p)) for w in walls for p in ring[:1])
        assert d == pytest.approx(30.0, rel=0.02)
    assert len(buffer_rings_um(walls, 120.0)) == 1  # grown walls that meet merge into one outline
    assert buffer_rings_um(walls, 0.0) == []


def test_buffer_pieces_tile_the_grown_walls_without_holes_so_a_viewer_can_fill_them():
    frame = [np.array([[0, 0], [1000, 0], [1000, 40], [0, 40]]), np.array([[0, 960], [1000, 960], [1000, 1000],
             [0, 1000]]), np.array([[0, 0], [40, 0], [40, 1000], [0, 1000]]),
             np.array([[960, 0], [1000, 0], [1000, 1000], [960, 1000]])]  # a square wall with a room inside
    grown = shapely.union_all([Polygon(w).buffer(50.0, quad_segs=4) for w in frame])
    assert len(grown.interiors) == 1 and len(buffer_rings_um(frame, 50.0)) == 2  # outline and the room's
    pieces = [Polygon(p) for p in buffer_pieces_um(frame, 50.0)]
    assert all(not p.interiors for p in pieces) and len(pieces) >= 2
    assert shapely.union_all(pieces).symmetric_difference(grown).area < 1e-6 * grown.area
    assert sum(p.area for p in pieces) == pytest.approx(grown.area, rel=1e-9)  # no overlaps


def test_swarm_outline_spans_length_along_heading_and_width_across():
    corners = swarm_outline_um(Swarm(stamp_ns=0, x_um=10.0, y_um=20.0, heading_rad=math.pi / 2, length_um=200.0), 60.0)
    np.testing.assert_allclose(corners.mean(axis=0), [10.0, 20.0])
    np.testing.assert_allclose(np.ptp(corners, axis=0), [60.0, 200.0], atol=1e-9)


def test_the_arena_border_keeps_the_buffer_too_as_the_planners_treat_it():
    walls = [np.array([[400, 400], [600, 400], [600, 600], [400, 600]])]
    pieces = shapely.union_all([Polygon(p) for p in buffer_pieces_um(walls, 50.0, (1000.0, 1000.0))])
    assert pieces.contains(Point(20, 500)) and pieces.contains(Point(500, 980)) and pieces.contains(Point(370, 500))
    assert not pieces.contains(Point(200, 200)) and pieces.within(Polygon([(0, 0), (1000, 0), (1000, 1000),
                                                                          (0, 1000)]).buffer(1e-6))
    assert pieces.area == pytest.approx(1000 * 1000 - 900 * 900 + 300 * 300 - 4 * 50 * 50 * (1 - math.pi / 4),
                                        rel=0.01)
