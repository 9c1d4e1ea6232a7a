"""The rig's emergency stop on the bus: a latch that any machine of the rig sets and only a person clears.

``swarmbus estop`` puts the latch on ``swarmbus/<rig>/@sys/estop``. Every host keeps the last state it heard
and answers ``swarmbus/<rig>/@sys/estop-state/<host>`` with it, so a node that starts (or restarts) while the
latch is set learns it at once; every node runtime hands the latch to its plugin's ``on_estop``, and the
actuators switch their output off and keep it off whatever commands still arrive. The latch lives as long
as a host of the rig runs.
"""

from __future__ import annotations

import contextlib
import getpass
import json
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import zenoh

from swarmbus.runtime.bus import sys_key


@dataclass
class EstopState:
    """The latch: whether it is set, why, by whom and when (wall clock)."""

    latched: bool
    reason: str = ""
    by: str = ""
    wall_ns: int = 0

    def encode(self) -> bytes:
        return json.dumps(asdict(self)).encode()

    @classmethod
    def decode(cls, payload: bytes) -> EstopState | None:
        """The state in a payload, or None for one that is not a latch message."""
        try:
            data = json.loads(payload)
            return cls(bool(data["latched"]), str(data.get("reason", "")), str(data.get("by", "")),
                       int(data.get("wall_ns", 0)))
        except (ValueError, KeyError, TypeError):
            return None


def estop_key(rig: str) -> str:
    """Where the latch is set and cleared."""
    return sys_key(rig, "estop")


def estop_state_key(rig: str, host: str = "*") -> str:
    """The queryable of a host (``*``: every host) that answers with the latch as it last heard it."""
    return sys_key(rig, "estop-state", host)


def person() -> str:
    """Who sets the latch: user@machine."""
    return f"{getpass.getuser()}@{socket.gethostname()}"


def query_estop(session: zenoh.Session, rig: str, timeout_s: float = 0.5) -> dict[str, EstopState]:
    """Every host's view of the latch, by host name."""
    out: dict[str, EstopState] = {}
    for reply in session.get(estop_state_key(rig), timeout=timeout_s):
        if reply.ok is not None and (state := EstopState.decode(reply.ok.payload.to_bytes())) is not None:
            out[str(reply.ok.key_expr).rsplit("/", 1)[-1]] = state
    return out


class EstopKeeper:
    """A host's copy of the latch: it hears every change, says it, and answers queries with the last state."""

    def __init__(self, session: zenoh.Session, rig: str, host: str, say: Callable[[str], Any]) -> None:
        self.rig, self.host, self._say = rig, host, say
        self.state = EstopState(False)
        self._lock = threading.Lock()
        others = query_estop(session, rig, timeout_s=0.3)  # a host that joins a latched rig is latched too
        latched = [s for s in others.values() if s.latched]
        if latched:
            self.state = max(latched, key=lambda s: s.wall_ns)
        self._sub = session.declare_subscriber(estop_key(rig), self._on_latch)
        self._queryable = session.declare_queryable(estop_state_key(rig, host), self._on_query)

    def _on_latch(self, sample: zenoh.Sample) -> None:
        state = EstopState.decode(sample.payload.to_bytes())
        if state is None:
            return
        with self._lock:
            self.state = state
        if state.latched:
            self._say(f"[bold red]E-STOP latched[/bold red] by {state.by}: {state.reason or 'no reason given'}. "
                      f"Actuators are off until `swarmbus estop --clear`.")
        else:
            self._say(f"[yellow]e-stop cleared[/yellow] by {state.by}: actuators follow commands again.")

    def _on_query(self, query: zenoh.Query) -> None:
        with self._lock:
            payload = self.state.encode()
        query.reply(estop_state_key(self.rig, self.host), payload)

    def close(self) -> None:
        for entity in (self._sub, self._queryable):
            with contextlib.suppress(Exception):
                entity.undeclare()


def send_estop(session: zenoh.Session, rig: str, latched: bool, reason: str = "") -> EstopState:
    """Set or clear the latch on the bus; returns what was sent."""
    state = EstopState(latched, reason, person(), time.time_ns())
    session.put(estop_key(rig), state.encode(), congestion_control=zenoh.CongestionControl.BLOCK)
    return state
