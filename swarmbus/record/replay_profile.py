"""Replay: a recording published back onto the bus, optionally driving replacement nodes.

``replay_profile`` builds a run from a recording: a ``replay`` node (see ``swarmbus_plugins.replay``) that
publishes the recorded messages at their stamps, and for every ``--replace NODE=SPEC`` a node started from a
profile (``SPEC`` = ``profile.toml`` for its node of the same name, ``profile.toml:OTHER`` for another
node, or a plugin name with its defaults). With replacements only the topics they consume are replayed
(plus ``truth``, so the new recording can be reported), and never a message the replaced node published:
the recorded detections drive, say, RRT* instead of ORRT* on exactly the situations the rig saw.

``speed`` > 0 paces the replay on the wall clock (stamps rewritten to wall time, ``speed`` times faster);
``speed`` = 0 replays under the sim clock with the recording's step, as fast as the nodes allow and
deterministically. Replacement controllers run open loop: the recorded swarm does not answer their commands.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarmbus.config.profile import Profile, load_profile, validate
from swarmbus.contract.errors import SwarmbusError
from swarmbus.record.mcap_file import Recording, read_recording

#: The replay node's own pacing topic under the sim clock (it publishes the recorded messages one round later).
CLOCK_TOPIC = "replay/clock"


@dataclass
class Replacement:
    """``--replace NODE=SPEC`` resolved: the recorded node it stands in for and the node table it runs."""

    node: str
    table: dict[str, Any]
    origin: str


def parse_replace(text: str) -> Replacement:
    """``NODE=profile.toml``, ``NODE=profile.toml:OTHER`` or ``NODE=plugin``; errors name what is allowed."""
    from swarmbus.config.registry import registry, unknown_name_message

    node, sep, spec = text.partition("=")
    node, spec = node.strip(), spec.strip()
    if not sep or not node or not spec:
        raise SwarmbusError(f"--replace {text!r}: expected NODE=PROFILE.toml[:NODE] or NODE=PLUGIN, e.g. "
                            f"--replace planner=profiles/ab/planner-rrt.toml.")
    file, _, other = spec.partition(".toml")
    if _ or spec.endswith(".toml"):
        path = Path(file + ".toml")
        name = other.lstrip(":") or node
        prof = load_profile(path)
        tables = prof.data.get("nodes", {})
        if name not in tables:
            raise SwarmbusError(f"--replace {text!r}: {path} has no node {name!r}; its nodes: "
                                f"{', '.join(sorted(tables))}.")
        table = {k: v for k, v in tables[name].items() if k in ("plugin", "params", "rate_hz")}
        return Replacement(node, table, f"{path}:{name}")
    if spec not in registry().plugins:
        raise SwarmbusError(f"--replace {text!r}: " + unknown_name_message("plugin", spec, sorted(registry().plugins)))
    return Replacement(node, {"plugin": spec}, f"plugin {spec}")


def recorded_profile(rec: Recording) -> tuple[Path, dict[str, Any]]:
    """The profile path and resolved table stored in a recording's metadata."""
    meta = rec.metadata.get("profile", {})
    try:
        data = json.loads(meta.get("resolved", "{}"))
    except json.JSONDecodeError:
        data = {}
    return Path(meta.get("path", str(rec.path))), data


def replay_profile(recording: str | Path, replacements: list[Replacement], speed: float = 1.0,
                   topics: list[str] | None = None) -> tuple[Profile, float]:
    """The profile of a replay run and its duration in seconds of its clock."""
    from swarmbus.config.registry import registry

    if speed < 0:
        raise SwarmbusError(f"--speed {speed:g}: give a factor > 0 (wall clock) or 0 (sim clock, as fast as "
                            f"possible).")
    rec = read_recording(recording, decode=False)
    if not rec.messages:
        raise SwarmbusError(f"{recording}: the recording holds no messages to replay.")
    src_path, src = recorded_profile(rec)
    recorded = sorted(rec.topics - {CLOCK_TOPIC})
    nodes: dict[str, Any] = {}
    consumed: set[str] = set()
    produced: set[str] = set()
    for r in replacements:
        cls = registry().plugin(r.table["plugin"]).cls
        consumed.update(cls.inputs)
        produced.update(cls.outputs)
        nodes[r.node] = r.table
    if topics is None:
        topics = sorted((consumed - produced) | ({"truth"} & set(recorded))) if replacements else recorded
    optional = {t for r in replacements for t in registry().plugin(r.table["plugin"]).cls.optional_inputs}
    topics = [t for t in topics if t in recorded or t not in optional]  # a plugin works without those
    missing = [t for t in topics if t not in recorded]
    if missing:
        raise SwarmbusError(f"{recording}: the replacement nodes consume topic(s) {', '.join(missing)}, which the "
                            f"recording does not contain; it holds {', '.join(recorded)}.")
    step_s = float(src.get("clock", {}).get("step_s", 0.1))
    stamps = [m.stamp_ns for m in rec.messages if m.topic in topics]
    span_s = (max(stamps) - min(stamps)) / 1e9 if stamps else 0.0
    nodes["replay"] = {"plugin": "replay", "rate_hz": (1.0 / step_s) if speed == 0 else 50.0,
                       "params": {"path": str(Path(recording).resolve()), "topics": topics, "speed": float(speed),
                                  "skip_sources": [r.node for r in replacements]}}
    data: dict[str, Any] = {"rig": src.get("rig", "replay"), "seed": int(src.get("seed", 0)), "nodes": nodes,
                            "clock": {"mode": "sim", "step_s": step_s} if speed == 0 else {"mode": "wall"},
                            "description": f"replay of {recording}"}
    if "world" in src:
        data["world"] = src["world"]
        data["_world_dir"] = str(src_path.parent)
    duration = span_s + step_s if speed == 0 else span_s / speed + 1.0
    return validate(Path(recording), data), duration
