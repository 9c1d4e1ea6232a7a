"""The ``scene`` tool: draws the maze, the swarm, the targets and the planned paths as ``foxglove.SceneUpdate``.

Recorded on the ``scene`` topic, it makes a run open in Foxglove's 3D panel as a picture of the paper's
Fig. 5 / Fig. 8: walls, every candidate path (grey), the selected path (green), the targets (orange while
active, grey once tracked), the swarm as an oriented ribbon with its heading, and its trajectory (red).
Drawn in millimetres (frame ``maze_mm``) so a 3 mm maze fits Foxglove's default view.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

from swarmbus.contract.foxglove import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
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
from swarmbus.contract.messages import Candidates, SelectedPath, Swarm, Targets, Time
from swarmbus.contract.plugin import Plugin, param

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


class Scene(Plugin):
    """Publishes ``foxglove.SceneUpdate`` on ``scene``: maze, candidate and selected paths, targets, swarm, trail."""

    name = "scene"
    kind = "tool"
    Params = SceneParams
    inputs = ("swarm", "targets", "candidates", "path")
    outputs = ("scene",)
    default_rate_hz = 5.0
    reactive = False

    def start(self) -> None:
        self.swarm: Swarm | None = None
        self.targets: Targets | None = None
        self.candidates: Candidates | None = None
        self.path: SelectedPath | None = None
        self.trail: deque[tuple[float, float]] = deque(maxlen=self.params.trail_points)
        self.next_maze_ns = 0

    def on_message(self, topic: str, msg: Any) -> None:
        setattr(self, topic, msg)
        if topic == "swarm" and not msg.lost:
            self.trail.append((msg.x_um, msg.y_um))

    def on_tick(self, now_ns: int) -> None:
        stamp = Time.from_ns(now_ns)
        entities = []
        if now_ns >= self.next_maze_ns and self.node.world is not None:
            entities.append(maze_entity(self.node.world, stamp))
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


@hookimpl
def register_plugins(register):  # type: ignore[no-untyped-def]
    register(Scene)


@hookimpl
def register_topics(register):  # type: ignore[no-untyped-def]
    register("scene", SceneUpdate)
