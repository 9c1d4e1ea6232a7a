"""The ``replay`` node: publishes a recording's messages at their stamps (see :mod:`swarmbus.record.replay_profile`)."""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Any, ClassVar

import msgspec

from swarmbus.config.registry import registry
from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.messages import TOPICS, Time
from swarmbus.contract.plugin import Plugin, param
from swarmbus.record.mcap_file import read_recording
from swarmbus.record.replay_profile import CLOCK_TOPIC


@dataclass
class ReplayParams:
    path: str = param("", "The recording (MCAP) to publish")
    topics: list[str] = param([], "Topics to publish; empty = every recorded topic")
    speed: float = param(1.0, "Wall clock: this many times real time; 0 = sim clock, one step per tick", ge=0.0)
    skip_sources: list[str] = param([], "Leave out messages these recorded nodes published (the replaced ones)")


class ReplayPlugin(Plugin):
    """Publishes a recording's messages back onto the bus at their stamps, then asks the run to stop.

    Under the sim clock (``speed`` = 0, the node ticking once a step) a tick publishes a pacing message on
    ``replay/clock`` to itself, and on receiving it (one round later, after every rate-driven node has
    ticked) publishes the messages stamped up to the step's time, so consumers see them exactly when the
    recorded run's nodes did. Under the wall clock stamps are moved to wall time and the replay runs
    ``speed`` times faster than recorded. The runtime gives every message a new header (source ``replay``).
    """

    name = "replay"
    kind = "tool"
    Params = ReplayParams
    inputs: ClassVar[tuple[str, ...]] = (CLOCK_TOPIC,)
    default_rate_hz = 10.0

    def start(self) -> None:
        rec = read_recording(self.params.path, topics=set(self.params.topics) or None)
        types = {**TOPICS, **registry().topics}
        skip = set(self.params.skip_sources)
        rows = [m for m in rec.messages if m.topic != CLOCK_TOPIC and m.data.get("source") not in skip]
        rows.sort(key=lambda m: m.stamp_ns)
        self.stamps = [m.stamp_ns for m in rows]
        self.items: list[tuple[str, Any]] = [(m.topic, _typed(m.data, types.get(m.topic))) for m in rows]
        self.next = 0
        self.t0_rec = self.stamps[0] if self.stamps else 0
        self.t0_wall: int | None = None
        self.finished = False

    def on_tick(self, now_ns: int) -> None:
        if self.params.speed == 0:
            if self.next < len(self.items) and self.stamps[self.next] <= now_ns:
                self.node.publish(CLOCK_TOPIC, {"stamp_ns": now_ns})
            elif self.next >= len(self.items):
                self._finish()
            return
        if self.t0_wall is None:
            self.t0_wall = now_ns
        upto = self.t0_rec + int((now_ns - self.t0_wall) * self.params.speed)
        end = bisect.bisect_right(self.stamps, upto)
        for topic, msg in self.items[self.next:end]:
            stamp = self.t0_wall + int((_stamp(msg) - self.t0_rec) / self.params.speed)
            self.node.publish(topic, _restamped(msg, stamp))
        self.next = max(self.next, end)
        if self.next >= len(self.items):
            self._finish()

    def on_message(self, topic: str, msg: Any) -> None:
        now = msg["stamp_ns"] if isinstance(msg, dict) else msg.stamp_ns
        end = bisect.bisect_right(self.stamps, now)
        for t, m in self.items[self.next:end]:
            self.node.publish(t, m)
        self.next = max(self.next, end)

    def _finish(self) -> None:
        if not self.finished:
            self.finished = True
            self.node.request_stop("replay finished")


def _typed(data: dict[str, Any], msg_type: type | None) -> Any:
    return msgspec.convert(data, msg_type) if msg_type is not None else data


def _stamp(msg: Any) -> int:
    return msg["stamp_ns"] if isinstance(msg, dict) else msg.stamp_ns


def _restamped(msg: Any, stamp: int) -> Any:
    if isinstance(msg, dict):
        return {**msg, "stamp_ns": stamp}
    changes: dict[str, Any] = {"stamp_ns": stamp}
    if hasattr(msg, "timestamp"):
        changes["timestamp"] = Time.from_ns(stamp)
    return msgspec.structs.replace(msg, **changes)


@hookimpl
def register_plugins(register):  # type: ignore[no-untyped-def]
    register(ReplayPlugin)
