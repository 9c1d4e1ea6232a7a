"""The latency chain of a recording: for each command, how long after the camera frame it acted on it was made.

Every message carries ``source``, ``seq`` and the ids (``"node/seq"``) of the messages it was computed from
(``parents``), and under the wall clock ``wall_ns``, its publication time on the sender's wall clock. From a
command we follow the parents back to frames (:mod:`swarmbus.analysis.lineage`); of all chains the one to
the newest frame counts (the freshest picture the command acted on), with the planning time on it taken
out: a ``candidates`` message spends ``plan_time_s`` per planned path, which the issue's camera-to-command
figure excludes.

Across machines the figures include the offset between the hosts' wall clocks; ``swarmbus doctor`` measures
it (keep it well under a millisecond with chrony or PTP for meaningful figures).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmbus.analysis.lineage import Lineage, wall_clock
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


def latency_chain(recording: Recording | str | Path, frame_topic: str = "frame", command_topic: str = "command",
                  coil_topic: str = "coil") -> list[CommandLatency]:
    """Camera-to-command latency of every command of a wall-clock recording, planning time excluded.

    Commands without a frame among their ancestors (none yet, or not recorded) are left out, and so is
    everything of a sim-clock recording, whose messages carry no wall time.
    """
    rec = recording if isinstance(recording, Recording) else read_recording(recording)
    lineage = Lineage(rec)
    coil_after: dict[str, int] = {}
    for m in lineage.of_topic(coil_topic):
        if m.wall_ns:
            for parent in m.parents:
                if parent not in coil_after or m.wall_ns < coil_after[parent]:
                    coil_after[parent] = m.wall_ns
    freshest = lineage.freshest(frame_topic, wall_clock, net_of_planning=True)
    out = []
    for m in lineage.of_topic(command_topic):
        if not m.wall_ns:
            continue
        found = freshest(m.id)
        if found is None:
            continue
        start = float(found.origin_ns) + found.planning_s * 1e9
        coil = coil_after.get(m.id)
        out.append(CommandLatency(m.id, found.ids[0], found.ids, found.planning_s, (m.wall_ns - start) * 1e-9,
                                  (m.log_ns - start) * 1e-9 if m.log_ns else None,
                                  (coil - start) * 1e-9 if coil else None))
    return sorted(out, key=lambda c: lineage.messages[c.command].wall_ns)


def percentiles_ms(latencies: list[CommandLatency], field: str = "to_command_s") -> dict[str, float]:
    """Count (n), p50, p90, p99 and max of one figure of the latencies, in milliseconds (just n when none)."""
    values = np.array([getattr(c, field) for c in latencies if getattr(c, field) is not None], float) * 1e3
    if values.size == 0:
        return {"n": 0}
    return {"n": int(values.size), "p50_ms": float(np.percentile(values, 50)),
            "p90_ms": float(np.percentile(values, 90)), "p99_ms": float(np.percentile(values, 99)),
            "max_ms": float(values.max())}
