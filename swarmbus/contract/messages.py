"""Every message type on the bus, defined once as a msgspec Struct; JSON on the wire, JSON Schema for MCAP.

Field names follow ../shared/DESIGN.md and are relied on by tools and analysis scripts: add, never rename.
Every message carries ``stamp_ns``, the time it describes (simulated or wall), and a header that makes the
latency chain traceable: the node that sent it, its sequence number among that node's messages, and the
ids (``"node/seq"``) of the messages it was computed from.
"""

from __future__ import annotations

import base64
from typing import Any, ClassVar

import msgspec


class Header(msgspec.Struct, kw_only=True):
    """Fields every message carries; the runtime fills ``source``, ``seq``, ``parents`` and ``wall_ns``."""

    stamp_ns: int
    source: str = ""
    seq: int = 0
    parents: list[str] = []
    #: Wall time at publication under the wall clock; 0 under the sim clock so runs stay deterministic.
    wall_ns: int = 0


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
    """The JSON Schema of a message type, self-contained (only internal ``$ref``)."""
    if msg_type is None:
        return {"type": "object"}
    schema = msgspec.json.schema(msg_type)
    if "$ref" in schema and "$defs" in schema:
        name = schema["$ref"].rsplit("/", 1)[-1]
        defs = schema["$defs"]
        top = dict(defs[name])
        rest = {k: v for k, v in defs.items() if k != name}
        if rest:
            top["$defs"] = rest
        schema = _retarget_refs(top, name)
    for field in getattr(msg_type, "BASE64_FIELDS", ()):
        schema["properties"][field]["contentEncoding"] = "base64"
    return schema


def _retarget_refs(node: Any, top_name: str) -> Any:
    if isinstance(node, dict):
        return {k: ("#" if k == "$ref" and v == f"#/$defs/{top_name}" else _retarget_refs(v, top_name))
                for k, v in node.items()}
    if isinstance(node, list):
        return [_retarget_refs(v, top_name) for v in node]
    return node
