"""The latency chain of a recording: for each command, how long after the camera frame it acted on it was made.

Every message carries ``source``, ``seq`` and the ids (``"node/seq"``) of the messages it was computed from
(``parents``), and under the wall clock ``wall_ns``, its publication time on the sender's wall clock. From a
command we follow the parents back to frames; of all chains the one to the newest frame counts (the
freshest picture the command acted on), with the planning time on it taken out: a ``candidates`` message
spends ``plan_time_s`` per planned path, which the issue's camera-to-command figure excludes.

Across machines the figures include the offset between the hosts' wall clocks; ``swarmbus doctor`` measures
it (keep it well under a millisecond with chrony or PTP for meaningful figures).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarmbus.record.mcap_file import Recording, read_recording


@dataclass(frozen=True)
class CommandLatency:
    """One command's latency from its frame; ``*_s`` figures exclude ``planning_s``."""

    command: str
    frame: str
    chain: tuple[str, ...]
    planning_s: float
    #: command published (its wall_ns) minus frame published.
    to_command_s: float
    #: command received by the recorder (its log time; the actuator's host when recorded there) minus frame published.
    to_receipt_s: float | None
    #: first coil message computed from the command minus frame published.
    to_coil_s: float | None


@dataclass
class _Msg:
    topic: str
    wall_ns: int
    log_ns: int
    parents: list[str]
    planning_s: float


def _index(recording: Recording) -> dict[str, _Msg]:
    out: dict[str, _Msg] = {}
    for m in recording.messages:
        d: dict[str, Any] = m.data
        source, seq = d.get("source"), d.get("seq")
        if not source or not seq:
            continue
        planning = sum(float(p.get("plan_time_s", 0.0)) for p in d.get("paths", ()) if isinstance(p, dict))
        out[f"{source}/{seq}"] = _Msg(m.topic, int(d.get("wall_ns", 0)), m.receipt_ns, list(d.get("parents", ())),
                                      planning)
    return out


def latency_chain(recording: Recording | str | Path, frame_topic: str = "frame", command_topic: str = "command",
                  coil_topic: str = "coil") -> list[CommandLatency]:
    """Camera-to-command latency of every command of a wall-clock recording, planning time excluded.

    Commands without a frame among their ancestors (none yet, or not recorded) are left out, and so is
    everything of a sim-clock recording, whose messages carry no wall time.
    """
    rec = recording if isinstance(recording, Recording) else read_recording(recording)
    msgs = _index(rec)
    coil_after: dict[str, int] = {}
    for m in msgs.values():
        if m.topic == coil_topic and m.wall_ns:
            for parent in m.parents:
                if parent not in coil_after or m.wall_ns < coil_after[parent]:
                    coil_after[parent] = m.wall_ns
    best: dict[str, tuple[float, float, tuple[str, ...]] | None] = {}

    def freshest(mid: str) -> tuple[float, float, tuple[str, ...]] | None:
        """(frame wall_ns + planning on the way, planning s, chain from frame) of the best chain, or None."""
        if mid in best:
            return best[mid]
        best[mid] = None  # guards against a malformed recording whose parents loop
        m = msgs.get(mid)
        if m is None or not m.wall_ns:
            return None
        if m.topic == frame_topic:
            result: tuple[float, float, tuple[str, ...]] | None = (float(m.wall_ns), 0.0, (mid,))
        else:
            result = None
            for parent in m.parents:
                up = freshest(parent)
                if up is None:
                    continue
                score = up[0] - (up[1] + m.planning_s) * 1e9
                if result is None or score > result[0] - result[1] * 1e9:
                    result = (up[0], up[1] + m.planning_s, (*up[2], mid))
        best[mid] = result
        return result

    out = []
    for mid, m in msgs.items():
        if m.topic != command_topic or not m.wall_ns:
            continue
        found = freshest(mid)
        if found is None:
            continue
        frame_ns, planning, chain = found
        start = frame_ns + planning * 1e9
        coil = coil_after.get(mid)
        out.append(CommandLatency(mid, chain[0], chain, planning, (m.wall_ns - start) * 1e-9,
                                  (m.log_ns - start) * 1e-9 if m.log_ns else None,
                                  (coil - start) * 1e-9 if coil else None))
    return sorted(out, key=lambda c: msgs[c.command].wall_ns)


def summarize(latencies: list[CommandLatency], field: str = "to_command_s") -> dict[str, float]:
    """Count, p50, p90, p99 and max of one figure, in milliseconds."""
    values = np.array([getattr(c, field) for c in latencies if getattr(c, field) is not None], float) * 1e3
    if values.size == 0:
        return {"n": 0}
    return {"n": int(values.size), "p50_ms": float(np.percentile(values, 50)),
            "p90_ms": float(np.percentile(values, 90)), "p99_ms": float(np.percentile(values, 99)),
            "max_ms": float(values.max())}
