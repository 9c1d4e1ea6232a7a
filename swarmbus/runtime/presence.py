"""Presence on the bus: who is alive, where, and how far away.

Every node declares a Zenoh liveliness token ``swarmbus/<rig>/@sys/alive/<host>/<node>`` and every host one
for itself, ``swarmbus/<rig>/@sys/alive/<host>``, plus a queryable ``swarmbus/<rig>/@sys/ping/<host>`` that
answers with its wall time, swarmbus and plugin versions and its nodes. A token vanishes when its session
ends or its link's lease expires, so presence needs no heartbeat of our own; ``swarmbus status`` and
``swarmbus doctor`` read these, and each host logs when another host of its rig disappears or returns.
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from swarmbus.runtime.bus import SYS, sys_key

#: How often a host pings each other host it has seen, and how long a silence means it is lost (s).
PING_PERIOD_S = 0.5
LINK_SILENCE_S = 1.5


def alive_key(rig: str, host: str, node: str | None = None) -> str:
    """The liveliness token of a host, or of one of its nodes."""
    return sys_key(rig, "alive", host, node) if node else sys_key(rig, "alive", host)


def ping_key(rig: str, host: str) -> str:
    """The key of a host's ping queryable (``*`` for every host of the rig)."""
    return sys_key(rig, "ping", host)


def declare_node(session: zenoh.Session, rig: str, host: str, node: str) -> zenoh.LivelinessToken:
    """A node's liveliness token; it lives as long as the node's session (undeclare it to leave early)."""
    return session.liveliness().declare_token(alive_key(rig, host, node))


def parse_alive(key: str) -> tuple[str, str, str | None] | None:
    """(rig, host, node or None) of an ``alive`` token key, or None for another key."""
    parts = key.split("/")
    if len(parts) not in (5, 6) or parts[0] != "swarmbus" or parts[2] != SYS or parts[3] != "alive":
        return None
    return parts[1], parts[4], parts[5] if len(parts) == 6 else None


class HostPresence:
    """A running host's presence: its token, its ping queryable, and a line said when another host comes or goes.

    Another host counts as lost when its liveliness token goes (its session ended or the link's lease
    expired) or when it has not answered a ping for ``LINK_SILENCE_S``: a hub whose link is cut while it
    still sends may notice the lease only when the link returns, the pings do not depend on that.
    ``info`` makes what a ping answers, ``say`` prints a line, ``nodes_of`` names another host's nodes.
    """

    def __init__(self, session: zenoh.Session, rig: str, name: str, info: Callable[[], dict[str, Any]],
                 say: Callable[[str], Any], nodes_of: Callable[[str], list[str]]) -> None:
        self.name = name
        self.rig = rig
        self.session = session
        self.info = info
        self._say = say
        self._nodes_of = nodes_of
        self._lock = threading.Lock()
        self._others: dict[str, float | None] = {}  # host -> time it went missing (None while present)
        self._last_answer: dict[str, float] = {}
        self._closed = threading.Event()
        self.token = session.liveliness().declare_token(alive_key(self.rig, self.name))
        self.queryable = session.declare_queryable(ping_key(self.rig, self.name), self._on_ping)
        self.watch = session.liveliness().declare_subscriber(sys_key(self.rig, "alive", "*"), self._on_host_token,
                                                             history=True)
        self._pinger = threading.Thread(target=self._ping_loop, name="presence-ping", daemon=True)
        self._pinger.start()

    def _on_ping(self, query: zenoh.Query) -> None:
        query.reply(ping_key(self.rig, self.name), json.dumps(self.info()).encode())

    def _on_host_token(self, sample: zenoh.Sample) -> None:
        parsed = parse_alive(str(sample.key_expr))
        if parsed is None or parsed[2] is not None or parsed[1] == self.name:
            return
        if sample.kind == zenoh.SampleKind.DELETE:
            self._mark(parsed[1], False, "its liveliness token is gone: its session ended or the link's lease expired")
        else:
            self._mark(parsed[1], True)

    def _ping_loop(self) -> None:
        while not self._closed.wait(PING_PERIOD_S):
            for other in list(self._others):
                try:
                    answered = other in ping(self.session, self.rig, other, timeout_s=PING_PERIOD_S)
                except Exception:  # the session is closing
                    return
                now = time.monotonic()
                if answered:
                    self._last_answer[other] = now
                    self._mark(other, True)
                elif now - self._last_answer.setdefault(other, now) > LINK_SILENCE_S:
                    self._mark(other, False, f"it has not answered a ping for {LINK_SILENCE_S:g} s")

    def _mark(self, other: str, present: bool, why: str = "") -> None:
        """Record another host's presence; log each change."""
        nodes = ", ".join(sorted(self._nodes_of(other))) or "none"
        with self._lock:
            known = other in self._others
            was_present = known and self._others[other] is None
            if present and not known:
                self._others[other] = None
                self._last_answer[other] = time.monotonic()
                self._say(f"[green]host {other!r} joined[/green] rig {self.rig!r} (nodes: {nodes}).")
            elif present and not was_present:
                away = time.monotonic() - float(self._others[other])  # type: ignore[arg-type]
                self._others[other] = None
                self._last_answer[other] = time.monotonic()
                self._say(f"[green]host {other!r} is back[/green] after {away:.1f} s; its nodes "
                                        f"({nodes}) reach this host again and the loop resumes.")
            elif not present and was_present:
                self._others[other] = time.monotonic()
                self._say(
                    f"[bold red]host {other!r} lost[/bold red]: {why}. Its nodes ({nodes}) no longer reach this "
                    f"host; an actuator here turns its field off when its command watchdog expires. Nothing needs "
                    f"restarting: the loop resumes when {other!r} is back.")

    @property
    def others(self) -> dict[str, bool]:
        """Every other host seen so far and whether it is present now."""
        with self._lock:
            return {h: since is None for h, since in self._others.items()}

    def close(self) -> None:
        self._closed.set()
        self._pinger.join(timeout=2 * PING_PERIOD_S + 0.5)
        for entity in (self.watch, self.queryable, self.token):
            with contextlib.suppress(Exception):  # the session may already be closing
                entity.undeclare()


@dataclass
class PingResult:
    """One host's answer: what it said, the round-trip time and its wall clock's offset from ours."""

    host: str
    info: dict[str, Any]
    rtt_s: float
    offset_s: float


def ping(session: zenoh.Session, rig: str, host: str = "*", timeout_s: float = 1.0, tries: int = 1) -> dict[str, PingResult]:
    """Ping one host (or ``*``: all); with several tries each host keeps its answer of the shortest round trip.

    offset = remote wall time - midpoint of our send and receive times (as NTP does); its error is at most
    half the round trip.
    """
    best: dict[str, PingResult] = {}
    for _ in range(max(1, tries)):
        t0 = time.time_ns()
        # DROP: a ping must never wait on a congested (or cut) link; no answer is the answer.
        replies = session.get(ping_key(rig, host), timeout=timeout_s, congestion_control=zenoh.CongestionControl.DROP)
        for reply in replies:
            t2 = time.time_ns()
            if reply.ok is None:
                continue
            try:
                info = json.loads(reply.ok.payload.to_bytes())
            except ValueError:
                continue
            name = str(info.get("host", str(reply.ok.key_expr).rsplit("/", 1)[-1]))
            rtt = (t2 - t0) * 1e-9
            offset = (int(info.get("wall_ns", 0)) - (t0 + t2) / 2) * 1e-9
            if name not in best or rtt < best[name].rtt_s:
                best[name] = PingResult(name, info, rtt, offset)
    return best


@dataclass
class AliveEntry:
    """A liveliness token seen on the bus."""

    rig: str
    host: str
    node: str | None


def alive(session: zenoh.Session, rig: str = "*", timeout_s: float = 1.0) -> list[AliveEntry]:
    """Every host and node token alive now (``rig = "*"``: of every rig)."""
    out = []
    for reply in session.liveliness().get(f"swarmbus/{rig}/{SYS}/alive/**", timeout=timeout_s):
        if reply.ok is not None and (parsed := parse_alive(str(reply.ok.key_expr))) is not None:
            out.append(AliveEntry(*parsed))
    return sorted(out, key=lambda e: (e.rig, e.host, e.node or ""))


@dataclass
class Traffic:
    """What one node published during a sampling window."""

    count: int = 0
    topics: set[str] = field(default_factory=set)
    last_receipt_ns: int = 0
    last_lag_s: float | None = None

    def rate_hz(self, window_s: float) -> float:
        return self.count / window_s if window_s > 0 else 0.0


def sample_traffic(session: zenoh.Session, rig: str, window_s: float) -> dict[tuple[str, str], Traffic]:
    """Listen to every data topic for ``window_s``: per (rig, node), messages, topics and the last one's lag.

    The node comes from the attachment ``node:seq`` every runtime message carries; the lag is the receipt
    time here minus the message's ``wall_ns`` (publication, on the sender's wall clock).
    """
    traffic: dict[tuple[str, str], Traffic] = defaultdict(Traffic)
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.time_ns()
        parts = str(sample.key_expr).split("/", 2)
        att = sample.attachment
        if len(parts) < 3 or att is None:
            return
        node = att.to_bytes().split(b":", 1)[0].decode(errors="replace")
        payload = sample.payload.to_bytes()
        lag = _wall_lag(payload, now)
        with lock:
            t = traffic[(parts[1], node)]
            t.count += 1
            t.topics.add(parts[2])
            t.last_receipt_ns = now
            t.last_lag_s = lag

    sub = session.declare_subscriber(f"swarmbus/{rig}/**", on_sample)
    try:
        time.sleep(window_s)
    finally:
        sub.undeclare()
    with lock:
        return dict(traffic)


def _wall_lag(payload: bytes, now_ns: int) -> float | None:
    # wall_ns is written after the header's small fields; frames are large, so look only near the start.
    idx = payload.find(b'"wall_ns":', 0, 4096)
    if idx < 0:
        return None
    digits = payload[idx + 10:idx + 40].split(b",", 1)[0].split(b"}", 1)[0].strip()
    if not digits.isdigit() or int(digits) == 0:
        return None
    return (now_ns - int(digits)) * 1e-9
