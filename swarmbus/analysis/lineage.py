"""The parents chain of a recording: from any message back through the messages it was computed from.

Every published message carries ``source`` and ``seq`` (its id is ``"source/seq"``) and the ids of its inputs
in ``parents``. :class:`Lineage` indexes a recording by id and finds, for a message, the chain back to its
*freshest* ancestor on an origin topic (``frame``, or ``truth`` for a truth detector): of all chains the one
whose origin is newest on a given clock, optionally net of the planning time spent on the way (the
``plan_time_s`` of every planned path in a ``candidates`` message), ties going to the shorter chain. The
metrics' latency group and :mod:`swarmbus.analysis.latency` (and through it tools/bench_distributed.py)
both walk chains with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from swarmbus.contract.messages import message_id as _id
from swarmbus.record.mcap_file import Recording


@dataclass(frozen=True)
class Traced:
    """One recorded message as the chain walker sees it."""

    id: str
    topic: str
    data: dict[str, Any]
    #: When the recorder received it (ns, the recorder's wall clock).
    log_ns: int
    #: When its sender published it under the wall clock (ns); 0 under the sim clock.
    wall_ns: int
    parents: tuple[str, ...]
    #: Planning time this message spent (s): the summed ``plan_time_s`` of its planned paths.
    planning_s: float


#: A clock for the walk: a message's time in ns, or None when the message has none and cannot be on a chain.
Clock = Callable[[Traced], "int | None"]


@dataclass(frozen=True)
class Chain:
    """Messages from the origin (first) to the message asked about (last), and the planning time on them."""

    messages: tuple[Traced, ...]
    #: The origin's time on the walk's clock (ns).
    origin_ns: int
    #: Planning time spent by the messages of the chain (s), summed from the origin on.
    planning_s: float

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(m.id for m in self.messages)


def message_id(data: dict[str, Any]) -> str | None:
    """``"source/seq"`` of a published message (None for one that was never published by a node)."""
    source, seq = data.get("source"), data.get("seq")
    return _id(source, seq) if source and seq else None


def wall_clock(m: Traced) -> int | None:
    """The sender's publication time; None for a message without one (sim clock)."""
    return m.wall_ns or None


def receipt_clock(m: Traced) -> int:
    """The recorder's receipt time."""
    return m.log_ns


class Lineage:
    """Every published message of a recording by id, and the chains between them."""

    def __init__(self, recording: Recording) -> None:
        self.messages: dict[str, Traced] = {}
        for m in recording.messages:
            d = m.data
            mid = message_id(d)
            if mid is None:
                continue
            planning = sum(float(p.get("plan_time_s", 0.0)) for p in d.get("paths", ()) if isinstance(p, dict))
            self.messages[mid] = Traced(mid, m.topic, d, m.receipt_ns, int(d.get("wall_ns", 0)),
                                        tuple(d.get("parents", ())), planning)

    def of_topic(self, topic: str) -> list[Traced]:
        """The indexed messages of one topic, in recording order."""
        return [m for m in self.messages.values() if m.topic == topic]

    def freshest(self, origin: str, clock: Clock, *, net_of_planning: bool = False,
                 max_depth: int | None = None) -> Callable[[str], Chain | None]:
        """A function from a message id to its chain to the freshest ``origin`` ancestor (None: there is none).

        Freshest is the newest origin on ``clock`` (minus the chain's planning time with ``net_of_planning``),
        the shorter chain on a tie. Messages without a time on ``clock`` are on no chain; ``max_depth`` bounds
        how many parents deep the walk goes. Results are shared between the calls of the returned function.
        """
        memo: dict[str, Chain | None] = {}

        def score(c: Chain) -> tuple[float, int]:
            fresh = c.origin_ns - c.planning_s * 1e9 if net_of_planning else c.origin_ns
            return fresh, -len(c.messages)

        def walk(mid: str, depth: int) -> Chain | None:
            if mid in memo:
                return memo[mid]
            memo[mid] = None  # guards against a malformed recording whose parents loop
            m = self.messages.get(mid)
            t = clock(m) if m is not None else None
            if m is None or t is None:
                return None
            best: Chain | None = None
            if m.topic == origin:
                best = Chain((m,), t, 0.0)
            elif max_depth is None or depth < max_depth:
                for pid in m.parents:
                    up = walk(pid, depth + 1)
                    if up is not None and (best is None or score(up) > score(best)):
                        best = up
                if best is not None:
                    best = Chain((*best.messages, m), best.origin_ns, best.planning_s + m.planning_s)
            memo[mid] = best
            return best

        return lambda mid: walk(mid, 0)
