"""The ``scene`` tool: what Foxglove shows of a run, in the 3D panel and over the camera image.

- ``scene`` (``foxglove.SceneUpdate``): the paper's Fig. 5 / Fig. 8 in 3D: walls, every candidate path
  (grey), the selected path (green), the targets (orange while active, grey once tracked), the swarm as an
  oriented ribbon with its heading, and its trajectory (red). Drawn in millimetres (frame ``maze_mm``) so a
  3 mm maze fits Foxglove's default view.
- ``annotations`` (``foxglove.ImageAnnotations``): the swarm outline and heading, target circles with ids,
  the candidate and selected paths and the collision buffer, drawn on the camera image in its pixels.
- ``calibration`` (``foxglove.CameraCalibration``) and ``tf`` (``foxglove.FrameTransforms``, maze_mm ->
  the frame's ``frame_id``): the camera as a pinhole above the maze, so Foxglove lays the 3D scene over the
  image and the image into the 3D scene.
- ``motion`` (``swarmbus.Motion``): the swarm's distance to the selected path and its speed, for plots.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.foxglove import (
    ArrowPrimitive,
    CameraCalibration,
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    ImageAnnotations,
    LinePrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Vector3,
)
from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.messages import Candidates, Frame, SelectedPath, Swarm, Targets, Time
from swarmbus.contract.plugin import Plugin, param

from .annotations import buffer_pieces_um, buffer_rings_um, image_annotations
from .camera import CameraModel
from .motion import Motion, SpeedWindow, distance_to_polyline

FRAME = "maze_mm"
GREY = Color(0.45, 0.45, 0.45)
WALL = Color(0.15, 0.15, 0.15)
GREEN = Color(0.1, 0.75, 0.2)
ORANGE = Color(1.0, 0.55, 0.0)
RED = Color(0.85, 0.1, 0.1)
BLUE = Color(0.15, 0.35, 0.95)


def mm(xy_um: Any) -> Point3:
    return Point3(float(xy_um[0]) / 1000.0, float(xy_um[1]) / 1000.0, 0.0)


def yaw_pose(x_um: float, y_um: float, yaw_rad: float, z_mm: float = 0.0) -> Pose:
    return Pose(Vector3(x_um / 1000.0, y_um / 1000.0, z_mm),
                Quaternion(0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)))


def polyline(points_um: Any, color: Color, thickness_mm: float, closed: bool = False) -> LinePrimitive:
    return LinePrimitive(type=1 if closed else 0, thickness=thickness_mm, points=[mm(p) for p in points_um],
                         color=color)


def maze_entity(world: Any, stamp: Time) -> SceneEntity:
    """The arena border and every wall polygon as closed outlines."""
    w, h = world.size_um
    lines = [polyline([(0, 0), (w, 0), (w, h), (0, h)], WALL, 0.02, closed=True)]
    lines += [polyline(wall.tolist(), WALL, 0.015, closed=True) for wall in world.walls]
    return SceneEntity(timestamp=stamp, frame_id=FRAME, id="maze", frame_locked=True, lines=lines)


def swarm_entity(swarm: Swarm, stamp: Time, width_ratio: float) -> SceneEntity:
    """The swarm as a ribbon (a flat box along its heading) with a heading arrow; grey when lost."""
    colour = GREY if swarm.lost else BLUE
    pose = yaw_pose(swarm.x_um, swarm.y_um, swarm.heading_rad, 0.01)
    length = max(swarm.length_um, 1.0) / 1000.0
    return SceneEntity(timestamp=stamp, frame_id=FRAME, id="swarm", cubes=[
        CubePrimitive(pose=pose, size=Vector3(length, length * width_ratio, 0.01), color=colour)],
        arrows=[ArrowPrimitive(pose=pose, shaft_length=length * 0.6, shaft_diameter=0.01, head_length=0.06,
                               head_diameter=0.04, color=colour)])


#: A target's velocity arrow shows where it will be this many seconds ahead (straight, without bounces).
VELOCITY_ARROW_S = 5.0


def targets_entity(targets: Targets, stamp: Time) -> SceneEntity:
    """Targets as discs (orange while active), labelled with their id and, when the detector estimated it,
    their speed and its uncertainty, with an arrow to where they will be in 5 s."""
    spheres, texts, arrows = [], [], []
    for t in targets.targets:
        d = 2.0 * t.radius_um / 1000.0
        pose = yaw_pose(t.x_um, t.y_um, 0.0)
        spheres.append(SpherePrimitive(pose=pose, size=Vector3(d, d, 0.005), color=ORANGE if t.active else GREY))
        speed = math.hypot(t.vx_um_s, t.vy_um_s)
        label = f"target {t.id}"
        if t.active and speed > 0:
            label += f" {speed:.1f}±{t.vel_std_um_s:.1f} um/s" + (f" (unseen {t.unseen_s:.1f} s)" if t.unseen_s else "")
            length = speed * VELOCITY_ARROW_S / 1000.0
            arrows.append(ArrowPrimitive(pose=yaw_pose(t.x_um, t.y_um, math.atan2(t.vy_um_s, t.vx_um_s), 0.01),
                                         shaft_length=max(length - 0.03, 0.005), shaft_diameter=0.008,
                                         head_length=0.03, head_diameter=0.025, color=ORANGE))
        texts.append(TextPrimitive(pose=pose, color=Color(0, 0, 0), text=label))
    return SceneEntity(timestamp=stamp, frame_id=FRAME, id="targets", spheres=spheres, texts=texts, arrows=arrows)


@dataclass
class SceneParams:
    maze_every_s: float = param(2.0, "Redraw the maze this often (s), so a recording opened mid-way shows it.",
                                ge=0.1)
    trail_points: int = param(3000, "Swarm positions kept in the drawn trajectory.", ge=2)
    ribbon_width_ratio: float = param(0.3, "Width of the drawn swarm ribbon as a fraction of its length.", ge=0.01)
    camera_um_per_px: float = param(0.0, "Camera scale (um/px) for the image annotations and calibration; 0 takes "
                                         "the world's width over the frame's columns, as the blob detector does.",
                                    ge=0.0)
    camera_origin_um: list[float] = param([0.0, 0.0], "World position [x, y] (um) of the frame's bottom-left "
                                                      "corner, as the blob detector's origin_um.")
    swarm_width_um: float = param(60.0, "Width of the swarm outline drawn on the image (um).", ge=1.0)
    speed_window_s: float = param(1.0, "Window of the speed on `motion` (s), as the report's speed_window_s.",
                                  ge=0.01)


class Scene(Plugin):
    """Publishes the 3D ``scene``, the image ``annotations``, the camera's ``calibration`` and ``tf``, and ``motion``."""

    name = "scene"
    kind = "tool"
    Params = SceneParams
    inputs = ("swarm", "targets", "candidates", "path", "frame")
    outputs = ("scene", "annotations", "calibration", "tf", "motion")
    default_rate_hz = 5.0
    reactive = False

    def start(self) -> None:
        if len(self.params.camera_origin_um) != 2:
            raise SwarmbusError(f"nodes.{self.node.name}.params.camera_origin_um must be [x, y] in um, not "
                                f"{self.params.camera_origin_um!r}.")
        self.swarm: Swarm | None = None
        self.targets: Targets | None = None
        self.candidates: Candidates | None = None
        self.path: SelectedPath | None = None
        self.trail: deque[tuple[float, float]] = deque(maxlen=self.params.trail_points)
        self.next_maze_ns = 0
        self.frame_stamp: Time | None = None
        self.frame_id = "camera"
        self.camera: CameraModel | None = None
        self.speed = SpeedWindow(self.params.speed_window_s)
        self.last_speed = 0.0
        self._buffer_key: float | None = None
        self._buffer_shapes: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "frame":
            self._on_frame(msg)
            return
        setattr(self, topic, msg)
        if topic == "swarm" and not msg.lost:
            self.trail.append((msg.x_um, msg.y_um))
            self.last_speed = self.speed.add(msg.stamp_ns, msg.x_um, msg.y_um)

    def _on_frame(self, frame: Frame) -> None:
        """Keep the latest frame's stamp; learn the camera's size from the first frame (or a new frame id)."""
        self.frame_stamp = frame.timestamp
        if self.camera is not None and frame.frame_id == self.frame_id:
            return
        image = cv2.imdecode(np.frombuffer(frame.image_bytes(), np.uint8), cv2.IMREAD_GRAYSCALE)
        if image is None:
            self.node.log.warning("frame %s/%s is no image OpenCV can decode; no annotations", frame.source, frame.seq)
            return
        rows, cols = image.shape[:2]
        scale = self.params.camera_um_per_px
        world = self.node.world
        if scale <= 0:
            if world is None:
                self.node.log.warning("no [world] and camera_um_per_px = 0: the camera's scale is unknown; "
                                      "no annotations")
                return
            scale = world.width_um / cols
        origin = (float(self.params.camera_origin_um[0]), float(self.params.camera_origin_um[1]))
        self.camera = CameraModel(scale, (rows, cols), origin)
        self.frame_id = frame.frame_id
        self.next_maze_ns = 0  # publish the calibration and transform at once

    def _camera_messages(self, now_ns: int, stamp: Time) -> None:
        assert self.camera is not None
        k, r, p = self.camera.intrinsics()
        rows, cols = self.camera.shape
        self.node.publish("calibration", CameraCalibration(stamp_ns=now_ns, timestamp=self.frame_stamp or stamp,
                                                           frame_id=self.frame_id, width=cols, height=rows,
                                                           D=[0.0] * 5, K=k, R=r, P=p))
        (tx, ty, tz), (qx, qy, qz, qw) = self.camera.pose_in_maze_mm()
        self.node.publish("tf", FrameTransforms(stamp_ns=now_ns, transforms=[FrameTransform(
            timestamp=stamp, parent_frame_id=FRAME, child_frame_id=self.frame_id,
            translation=Vector3(tx, ty, tz), rotation=Quaternion(qx, qy, qz, qw))]))

    def _buffer(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """The walls grown by the latest sigma_h (pieces, rings), recomputed when sigma_h changes by 1 um."""
        sigma = self.candidates.sigma_h_um if self.candidates is not None else 0.0
        world = self.node.world
        if world is None or sigma <= 0:
            return [], []
        if self._buffer_key is None or abs(sigma - self._buffer_key) >= 1.0:
            self._buffer_key = sigma
            walls, arena = list(world.walls), (float(world.size_um[0]), float(world.size_um[1]))
            self._buffer_shapes = (buffer_pieces_um(walls, sigma, arena), buffer_rings_um(walls, sigma, arena))
        return self._buffer_shapes

    def on_tick(self, now_ns: int) -> None:
        stamp = Time.from_ns(now_ns)
        entities = []
        if now_ns >= self.next_maze_ns:
            if self.node.world is not None:
                entities.append(maze_entity(self.node.world, stamp))
            if self.camera is not None:
                self._camera_messages(now_ns, stamp)
            self.next_maze_ns = now_ns + int(self.params.maze_every_s * 1e9)
        if self.swarm is not None:
            entities.append(swarm_entity(self.swarm, stamp, self.params.ribbon_width_ratio))
        if len(self.trail) >= 2:
            entities.append(SceneEntity(timestamp=stamp, frame_id=FRAME, id="trajectory",
                                        lines=[polyline(self.trail, RED, 0.008)]))
        if self.targets is not None:
            entities.append(targets_entity(self.targets, stamp))
        if self.candidates is not None:
            lines = [polyline(p.points_um, GREY, 0.006) for p in self.candidates.paths if len(p.points_um) >= 2]
            entities.append(SceneEntity(timestamp=stamp, frame_id=FRAME, id="candidates", lines=lines))
        if self.path is not None and len(self.path.points_um) >= 2:
            entities.append(SceneEntity(timestamp=stamp, frame_id=FRAME, id="path",
                                        lines=[polyline(self.path.points_um, GREEN, 0.012)]))
        parents = [m for m in (self.swarm, self.targets, self.path) if m is not None]
        self.node.publish("scene", SceneUpdate(stamp_ns=now_ns, entities=entities), parents=parents)
        if self.camera is not None and self.frame_stamp is not None:
            notes = image_annotations(self.camera, self.frame_stamp, self.swarm, self.targets, self.candidates,
                                      self.path, self._buffer(), self.params.swarm_width_um)
            self.node.publish("annotations", notes, parents=parents)
        if self.swarm is not None:
            self.node.publish("motion", self._motion(), parents=[self.swarm])

    def _motion(self) -> Motion:
        assert self.swarm is not None
        error = -1.0
        if self.path is not None and len(self.path.points_um) >= 1 and not self.swarm.lost:
            error = distance_to_polyline(np.asarray(self.path.points_um), self.swarm.x_um, self.swarm.y_um)
        return Motion(stamp_ns=self.swarm.stamp_ns, distance_error_um=error, speed_um_s=self.last_speed,
                      heading_rad=self.swarm.heading_rad)


@hookimpl
def register_plugins(register):  # type: ignore[no-untyped-def]
    register(Scene)


@hookimpl
def register_topics(register):  # type: ignore[no-untyped-def]
    register("scene", SceneUpdate)
    register("annotations", ImageAnnotations)
    register("calibration", CameraCalibration)
    register("tf", FrameTransforms)
    register("motion", Motion)
