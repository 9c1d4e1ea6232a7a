"""Foxglove's well-known message types that swarmbus publishes, with exactly Foxglove's field names.

A channel whose schema is named ``foxglove.SceneUpdate`` (and JSON-encoded with these fields) opens in
Foxglove's 3D panel as a picture. Only the primitives swarmbus draws are modelled; lengths are in the units
of the frame they are drawn in (swarmbus uses millimetres, frame ``maze_mm``, so a maze fits the default view).
"""

from __future__ import annotations

from typing import ClassVar

import msgspec

from swarmbus.contract.messages import Header, Time


class Vector3(msgspec.Struct):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0


class Quaternion(msgspec.Struct):
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    w: float = 1.0


class Pose(msgspec.Struct):
    position: Vector3 = msgspec.field(default_factory=Vector3)
    orientation: Quaternion = msgspec.field(default_factory=Quaternion)


class Color(msgspec.Struct):
    r: float
    g: float
    b: float
    a: float = 1.0


class Point3(msgspec.Struct):
    x: float
    y: float
    z: float = 0.0


class Duration(msgspec.Struct):
    sec: int = 0
    nsec: int = 0


class LinePrimitive(msgspec.Struct, kw_only=True):
    #: 0 line strip, 1 line loop, 2 line list.
    type: int
    pose: Pose = msgspec.field(default_factory=Pose)
    thickness: float
    scale_invariant: bool = False
    points: list[Point3]
    color: Color
    colors: list[Color] = []
    indices: list[int] = []


class CubePrimitive(msgspec.Struct, kw_only=True):
    pose: Pose
    size: Vector3
    color: Color


class SpherePrimitive(msgspec.Struct, kw_only=True):
    pose: Pose
    size: Vector3
    color: Color


class ArrowPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose
    shaft_length: float
    shaft_diameter: float
    head_length: float
    head_diameter: float
    color: Color


class TextPrimitive(msgspec.Struct, kw_only=True):
    pose: Pose
    billboard: bool = True
    font_size: float = 12.0
    scale_invariant: bool = True
    color: Color
    text: str


class KeyValuePair(msgspec.Struct):
    key: str
    value: str


class SceneEntity(msgspec.Struct, kw_only=True):
    timestamp: Time
    frame_id: str
    id: str
    lifetime: Duration = msgspec.field(default_factory=Duration)
    frame_locked: bool = False
    metadata: list[KeyValuePair] = []
    arrows: list[ArrowPrimitive] = []
    cubes: list[CubePrimitive] = []
    spheres: list[SpherePrimitive] = []
    cylinders: list[dict] = []
    lines: list[LinePrimitive] = []
    triangles: list[dict] = []
    texts: list[TextPrimitive] = []
    models: list[dict] = []


class SceneEntityDeletion(msgspec.Struct, kw_only=True):
    timestamp: Time
    #: 0 deletes the entity ``id``, 1 deletes every entity.
    type: int
    id: str = ""


class SceneUpdate(Header, kw_only=True):
    """``foxglove.SceneUpdate`` plus swarmbus's header fields (Foxglove ignores fields it does not know)."""

    SCHEMA: ClassVar[str] = "foxglove.SceneUpdate"

    deletions: list[SceneEntityDeletion] = []
    entities: list[SceneEntity] = []
