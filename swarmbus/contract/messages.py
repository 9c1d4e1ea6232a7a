"""Every message type on the bus, defined once as a msgspec Struct; JSON on the wire, JSON Schema for MCAP.

Field names follow ../shared/DESIGN.md and are relied on by tools and analysis scripts: add, never rename.
Every message carries ``stamp_ns``, the time it describes (simulated or wall), and a header that makes the
latency chain traceable: the node that sent it, its sequence number among that node's messages, and the
ids (``"node/seq"``) of the messages it was computed from.
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from typing import Any, ClassVar

import msgspec
from msgspec import UNSET, UnsetType


class Header(msgspec.Struct, kw_only=True):
    """Fields every message carries; the runtime fills ``source``, ``seq``, ``parents`` and ``wall_ns``."""

    stamp_ns: int
    source: str = ""
    seq: int = 0
    parents: list[str] = []
    #: Wall time at publication under the wall clock; 0 under the sim clock so runs stay deterministic.
    wall_ns: int = 0


def message_id(source: str, seq: int) -> str:
    """The id by which other messages name a message in their ``parents``: ``"source/seq"``."""
    return f"{source}/{seq}"


def fill_header(msg: Any, source: str, seq: int, parents: Sequence[Any] = (), wall_ns: int | None = None) -> None:
    """The publish rule, the same on the bus and in :class:`~swarmbus.contract.testing.LocalNode`.

    A message (a Struct with a ``source`` field) gets the publishing node's name, its sequence number and
    the ids of the ``parents`` that were themselves published (a parent without a source has no id and is
    left out); ``wall_ns`` is set where given (publication time under the wall clock), else left as it is.
    Anything else is published untouched.
    """
    if not (isinstance(msg, msgspec.Struct) and hasattr(msg, "source")):
        return
    msg.source = source
    msg.seq = seq
    msg.parents = [message_id(p.source, p.seq) for p in parents if getattr(p, "source", "")]
    if wall_ns is not None:
        msg.wall_ns = wall_ns


class Swarm(Header, kw_only=True):
    """The detected swarm: centre and length in micrometres, heading in radians, or ``lost``."""

    x_um: float = 0.0
    y_um: float = 0.0
    heading_rad: float = 0.0
    length_um: float = 0.0
    confidence: float = 0.0
    lost: bool = False


class Target(msgspec.Struct, kw_only=True):
    """One mobile target: a circle that is active until the swarm has tracked it.

    ``vx_um_s``, ``vy_um_s`` are its estimated velocity; ``pos_std_um`` and ``vel_std_um_s`` the standard
    deviations of the position and velocity estimates (0 where the source knows them exactly, as the truth);
    ``unseen_s`` > 0 says the detector has not seen it for that long and reports its prediction.
    """

    id: int
    x_um: float
    y_um: float
    radius_um: float
    active: bool = True
    vx_um_s: float = 0.0
    vy_um_s: float = 0.0
    pos_std_um: float = 0.0
    vel_std_um_s: float = 0.0
    unseen_s: float = 0.0


class Targets(Header, kw_only=True):
    """Every detected target."""

    targets: list[Target] = []


class PlannedPath(msgspec.Struct, kw_only=True):
    """One planned path to one target, with the figures OMPL's benchmark logs record."""

    target_id: int
    points_um: list[tuple[float, float]]
    length_um: float
    plan_time_s: float
    success: bool = True
    planner: str = ""
    tree_size: int = 0
    min_clearance_um: float = 0.0
    #: True when the path was rebuilt from the previous cycle's path (a warm start), not planned from scratch.
    warm: bool = False
    #: The point the path was planned to: the target's aim point (topic ``aim``) where the planner honours
    #: one, else its detected position; None from planners that do not say.
    goal_um: tuple[float, float] | None = None


class Candidates(Header, kw_only=True):
    """One planned path per active target (eqs. 4-5)."""

    paths: list[PlannedPath] = []
    sigma_h_um: float = 0.0


class Intercept(msgspec.Struct, kw_only=True):
    """When and where the swarm is predicted to meet one target: ``t_s`` seconds after the message's stamp at
    ``(x_um, y_um)``; ``reachable`` is False when no meeting exists within the selector's horizon, and
    ``reason`` then says why."""

    target_id: int
    t_s: float
    x_um: float
    y_um: float
    reachable: bool = True
    reason: str = ""


class SelectedPath(Header, kw_only=True):
    """The selected path and the immediate target (eq. 6); ``target_id`` is -1 when nothing is selected.

    Predictive selectors also report every active target's ``intercepts``, the visiting ``order`` they
    decided on (immediate target first), the predicted time until the last target is tracked
    (``makespan_s``, 0 when not predicted) and the wall time the decision took (``select_time_s``).
    """

    target_id: int
    points_um: list[tuple[float, float]]
    length_um: float
    pending_ids: list[int] = []
    intercepts: list[Intercept] = []
    order: list[int] = []
    makespan_s: float = 0.0
    select_time_s: float = 0.0


class Aim(msgspec.Struct, kw_only=True):
    """Plan target ``target_id``'s path to ``(x_um, y_um)``, where the swarm is to meet it, not to where it is."""

    target_id: int
    x_um: float
    y_um: float


class Aims(Header, kw_only=True):
    """Aim points for the planner (topic ``aim``), published by predictive selectors.

    The contract: a planner that reads ``aim`` plans each active target's candidate path to its aim point
    when the latest ``Aims`` is at most ``valid_s`` old and names the target, else to the target's detected
    position; it says which in ``PlannedPath.goal_um``. A planner that ignores the topic still works with the
    selectors, which then reckon from paths to the targets' current positions.
    """

    aims: list[Aim] = []
    valid_s: float = 2.0


class Command(Header, kw_only=True):
    """The field's direction and pitch angles and the controller's internals that produced them."""

    alpha_d_rad: float
    gamma_v_rad: float
    e_um: float = 0.0
    s: float = 0.0
    u: float = 0.0
    case: int = 0
    segment: int = 0
    #: False asks the actuator to switch the field off (no path, swarm lost, finished).
    enabled: bool = True
    #: Only from a controller in the reference-point reading (absent otherwise, so their presence says which
    #: reading made the command): the arc length by which the swarm lags the reference point M_d (um, negative
    #: when ahead), the signed cross-track distance to the current segment (um), and M_d itself (um).
    e_along_um: float | UnsetType = UNSET
    e_cross_um: float | UnsetType = UNSET
    ref_x_um: float | UnsetType = UNSET
    ref_y_um: float | UnsetType = UNSET


class Truth(Header, kw_only=True):
    """The simulator's ground truth, for metrics only: no controller or planner may read it."""

    swarm: Swarm
    targets: list[Target] = []
    collisions: int = 0


class Coil(Header, kw_only=True):
    """The coil driver's field vector and per-axis currents."""

    field_mT: tuple[float, float, float]
    currents_A: tuple[float, float, float]
    enabled: bool = True
    reason: str = ""


class Manual(Header, kw_only=True):
    """A person's steering from `swarmbus teleop`: the field they ask for, and whether they want control."""

    alpha_d_rad: float = 0.0
    gamma_v_rad: float = 0.0
    #: The field on (False: manual control with the field off).
    drive: bool = False
    #: True while the person holds manual control; False hands it back to the automatic controller.
    active: bool = False
    by: str = ""


class ControlMode(Header, kw_only=True):
    """Which node's commands the actuators obey: ``controller`` names it, empty for the automatic one (any)."""

    controller: str = ""


class Time(msgspec.Struct):
    """A Foxglove timestamp."""

    sec: int
    nsec: int

    @classmethod
    def from_ns(cls, ns: int) -> Time:
        return cls(ns // 1_000_000_000, ns % 1_000_000_000)


class Frame(Header, kw_only=True, rename={"data_b64": "data"}):
    """A camera image with exactly the fields of ``foxglove.CompressedImage`` (``data`` is base64)."""

    SCHEMA: ClassVar[str] = "foxglove.CompressedImage"
    BASE64_FIELDS: ClassVar[tuple[str, ...]] = ("data",)

    timestamp: Time
    frame_id: str = "camera"
    data_b64: str = ""
    format: str = "jpeg"

    @classmethod
    def from_bytes(cls, stamp_ns: int, data: bytes, fmt: str, frame_id: str = "camera") -> Frame:
        return cls(stamp_ns=stamp_ns, timestamp=Time.from_ns(stamp_ns), frame_id=frame_id,
                   data_b64=base64.b64encode(data).decode("ascii"), format=fmt)

    def image_bytes(self) -> bytes:
        return base64.b64decode(self.data_b64)


#: Builtin topics and their message types. Plugins add more through the ``register_topics`` hook.
TOPICS: dict[str, type[Header]] = {
    "frame": Frame,
    "swarm": Swarm,
    "targets": Targets,
    "candidates": Candidates,
    "path": SelectedPath,
    "aim": Aims,
    "command": Command,
    "truth": Truth,
    "coil": Coil,
    "manual": Manual,
    "mode": ControlMode,
}



def schema_name(msg_type: type | None, topic: str) -> str:
    """The schema name a recording uses: Foxglove's well-known name where the fields match exactly."""
    if msg_type is None:
        return f"swarmbus.{topic}"
    return getattr(msg_type, "SCHEMA", None) or f"swarmbus.{msg_type.__name__}"

_encoder = msgspec.json.Encoder()


def encode(msg: Any) -> bytes:
    """JSON bytes of a message (a Struct or a plain dict)."""
    return _encoder.encode(msg)


def decoder_for(msg_type: type | None) -> msgspec.json.Decoder:
    """A JSON decoder that validates into ``msg_type``, or into plain Python objects when it is None."""
    return msgspec.json.Decoder(msg_type) if msg_type is not None else msgspec.json.Decoder()


def json_schema(msg_type: type | None) -> dict[str, Any]:
    """The JSON Schema of a message type, self-contained and in the shapes every Foxglove-compatible viewer reads.

    msgspec's ``$ref``/``$defs`` are inlined (Lichtblick does not follow references), fixed-length tuples of
    one type become arrays with ``items`` (``field_mT``), objects without declared fields get an empty
    ``properties``, and a field no viewer's parser can type (``points_um``, a list of ``[x, y]`` pairs) is
    described under ``allOf`` instead of ``properties``: a JSON Schema validator still checks it in full,
    while a viewer builds its field list from ``properties`` alone and shows the field as plain JSON.
    """
    if msg_type is None:
        return {"type": "object", "properties": {}}
    schema = msgspec.json.schema(msg_type)
    defs = schema.pop("$defs", {})
    schema = _viewer_shape(_inline_refs(schema, defs, ()))
    for field in getattr(msg_type, "BASE64_FIELDS", ()):
        schema["properties"][field]["contentEncoding"] = "base64"
    return schema


def _inline_refs(node: Any, defs: dict[str, Any], seen: tuple[str, ...]) -> Any:
    """``node`` with every ``{"$ref": "#/$defs/X"}`` replaced by a copy of X; a recursive type is an error."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            name = ref.rsplit("/", 1)[-1]
            if name in seen:
                raise TypeError(f"message type {seen[0]} is recursive through {name}; a viewer's schema must "
                                f"be self-contained, so message types cannot refer to themselves.")
            extra = {k: v for k, v in node.items() if k != "$ref"}
            return {**_inline_refs(defs[name], defs, (*seen, name)), **_inline_refs(extra, defs, seen)}
        return {k: _inline_refs(v, defs, seen) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline_refs(v, defs, seen) for v in node]
    return node


_SCALARS = ("boolean", "string", "number", "integer")


def _viewer_shape(schema: dict[str, Any]) -> dict[str, Any]:
    """An object schema rewritten so Foxglove's and Lichtblick's JSON Schema parsers accept every field."""
    if schema.get("type") != "object":
        return schema
    schema = dict(schema)
    props: dict[str, Any] = {}
    hidden: dict[str, Any] = {}
    for name, prop in schema.get("properties", {}).items():
        prop = _viewer_field(prop)
        (props if _viewer_types(prop) else hidden)[name] = prop
    schema["properties"] = props
    if hidden:
        schema["allOf"] = [*schema.get("allOf", []), {"properties": hidden}]
    return schema


def _viewer_field(prop: dict[str, Any]) -> dict[str, Any]:
    """One field in the viewer's shapes: homogeneous tuples as arrays, nested objects recursively."""
    prop = dict(prop)
    items = prop.get("prefixItems")
    if prop.get("type") == "array" and items and prop.get("items") is False and all(i == items[0] for i in items):
        prop.pop("prefixItems")
        prop["items"] = items[0]
    if prop.get("type") == "object":
        prop.setdefault("properties", {})
        return _viewer_shape(prop)
    if prop.get("type") == "array" and isinstance(prop.get("items"), dict):
        prop["items"] = _viewer_field(prop["items"])
    return prop


def _viewer_types(prop: dict[str, Any]) -> bool:
    """Whether a viewer's parser can type this field (scalars, objects, arrays of scalars or objects)."""
    kind = prop.get("type")
    if isinstance(prop.get("oneOf"), list):
        return all(isinstance(alt.get("const"), int | float) for alt in prop["oneOf"])
    if kind in _SCALARS or kind == "object":
        return kind != "string" or prop.get("contentEncoding") in (None, "base64")
    if kind == "array" and isinstance(prop.get("items"), dict):
        item = prop["items"]
        return item.get("type") == "object" or (item.get("type") in _SCALARS and "contentEncoding" not in item)
    return False
