"""Messages dropped at a node's decode boundary: counted per topic and sender, logged and reported sparingly.

A node decodes each input against its topic's message type (msgspec: JSON syntax, field types, and no NaN or
infinity, which JSON cannot carry and msgspec refuses as out of range). A message that fails is dropped, never
handed to the plugin. :class:`DropCounter` keeps the count per (topic, sender node) with the last error and
the last ``node:seq`` attachment seen, and says when the next log line and report are due (at most once a
second), so a flood of garbage neither crashes the node nor its log. The node sends its counts to the host on
``@sys/dropped`` (the host shows them in ``swarmbus status`` and at the end of ``swarmbus up``); the recorder
writes each dropped message on the ``dropped`` topic (see :func:`dropped_record`).
"""

from __future__ import annotations

import base64
import json
import time
from dataclasses import dataclass, field

#: Topic on which the recorder keeps the messages it could not validate (a report each, raw bytes inside).
DROPPED_TOPIC = "dropped"
#: At most one log line and one report to the host per this many seconds.
REPORT_PERIOD_S = 1.0
#: The recorder keeps at most this many bytes of a dropped payload.
KEEP_PAYLOAD_BYTES = 65536


def sender_of(attachment: bytes | None) -> tuple[str, str]:
    """(sender node, ``node:seq``) from a sample's attachment; ``?`` when there is none or it is not ``node:seq``."""
    if not attachment:
        return "?", "?"
    text = attachment[:200].decode("utf-8", errors="replace")
    node, sep, seq = text.partition(":")
    if not sep or not node or not seq.isdigit():
        return "?", text
    return node, text


@dataclass
class DropEntry:
    """The drops of one (topic, sender)."""

    count: int = 0
    error: str = ""
    last_id: str = ""


@dataclass
class DropCounter:
    """Per (topic, sender) counts of dropped messages, with throttled log lines and reports."""

    period_s: float = REPORT_PERIOD_S
    entries: dict[tuple[str, str], DropEntry] = field(default_factory=dict)
    _last_log: float = -1e9
    _last_report: float = -1e9
    _unlogged: int = 0
    _dirty: bool = False

    @property
    def total(self) -> int:
        return sum(e.count for e in self.entries.values())

    def add(self, topic: str, sender: str, msg_id: str, error: str) -> str | None:
        """Count one drop; return the log line to write now, or None when one was written less than a period ago."""
        entry = self.entries.setdefault((topic, sender), DropEntry())
        entry.count += 1
        entry.error = error[:300]
        entry.last_id = msg_id
        self._unlogged += 1
        self._dirty = True
        now = time.monotonic()
        if now - self._last_log < self.period_s:
            return None
        self._last_log = now
        n, self._unlogged = self._unlogged, 0
        return (f"dropped {n} message(s) that failed to decode (total {self.total}); the last on '{topic}' from "
                f"{msg_id}: {entry.error}")

    def report_due(self) -> bool:
        """Whether counts changed since the last report and a period has passed since it."""
        return self._dirty and time.monotonic() - self._last_report >= self.period_s

    def report(self, node: str) -> bytes:
        """The ``@sys/dropped`` report of ``node``: every (topic, sender) with its count and last error."""
        self._dirty = False
        self._last_report = time.monotonic()
        return json.dumps({"node": node, "drops": [
            {"topic": t, "sender": s, "count": e.count, "error": e.error, "last": e.last_id}
            for (t, s), e in sorted(self.entries.items())]}).encode()


def dropped_record(topic: str, msg_id: str, error: str, payload: bytes, receipt_ns: int) -> bytes:
    """The JSON the recorder writes on ``dropped`` for a message it could not validate: what, from whom, why,
    and the payload itself (base64, the first ``KEEP_PAYLOAD_BYTES``), so a run keeps the evidence."""
    kept = payload[:KEEP_PAYLOAD_BYTES]
    return json.dumps({"stamp_ns": receipt_ns, "topic": topic, "sender": msg_id, "error": error[:300],
                       "size_bytes": len(payload), "payload_b64": base64.b64encode(kept).decode("ascii"),
                       "payload_truncated": len(kept) < len(payload)}).encode()
