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


class FrameTransform(msgspec.Struct, kw_only=True):
    """The pose of ``child_frame_id`` in ``parent_frame_id`` (``foxglove.FrameTransform``)."""

    timestamp: Time
    parent_frame_id: str
    child_frame_id: str
    translation: Vector3
    rotation: Quaternion


class FrameTransforms(Header, kw_only=True):
    """``foxglove.FrameTransforms``: the frames a viewer needs to lay one frame's drawing over another's."""

    SCHEMA: ClassVar[str] = "foxglove.FrameTransforms"

    transforms: list[FrameTransform] = []


class CameraCalibration(Header, kw_only=True):
    """``foxglove.CameraCalibration``: a pinhole camera's intrinsics, row-major ``K`` (3x3), ``R``, ``P`` (3x4)."""

    SCHEMA: ClassVar[str] = "foxglove.CameraCalibration"

    timestamp: Time
    frame_id: str
    width: int
    height: int
    distortion_model: str = "plumb_bob"
    D: list[float] = []
    K: list[float]
    R: list[float]
    P: list[float]


class Point2(msgspec.Struct):
    """A point in image coordinates: pixels from the top-left corner of the top-left pixel."""

    x: float
    y: float


class CircleAnnotation(msgspec.Struct, kw_only=True):
    timestamp: Time
    position: Point2
    diameter: float
    thickness: float
    fill_color: Color
    outline_color: Color


class PointsAnnotation(msgspec.Struct, kw_only=True):
    timestamp: Time
    #: 0 unknown, 1 points, 2 line loop, 3 line strip, 4 line list.
    type: int
    points: list[Point2]
    outline_color: Color
    outline_colors: list[Color] = []
    fill_color: Color = msgspec.field(default_factory=lambda: Color(0.0, 0.0, 0.0, 0.0))
    thickness: float = 1.0


class TextAnnotation(msgspec.Struct, kw_only=True):
    timestamp: Time
    position: Point2
    text: str
    font_size: float = 12.0
    text_color: Color
    background_color: Color = msgspec.field(default_factory=lambda: Color(0.0, 0.0, 0.0, 0.0))


class ImageAnnotations(Header, kw_only=True):
    """``foxglove.ImageAnnotations``: circles, polylines and texts drawn over a camera image in its pixels."""

    SCHEMA: ClassVar[str] = "foxglove.ImageAnnotations"

    circles: list[CircleAnnotation] = []
    points: list[PointsAnnotation] = []
    texts: list[TextAnnotation] = []
