"""The sim clock: the host advances simulated time step by step, in rounds, as fast as the nodes answer.

At each step the nodes whose rate is due are asked to tick (round 0). Every message published in a round
makes its subscribers due in the next round, at the same simulated time, so a frame is detected, planned on
and controlled before time moves on. A tick tells each node how many messages have been sent on every topic
so far; the node waits for all of them before it acts, and hands them to its plugin in a fixed order. So the
same seed gives the same messages, however the operating system schedules the processes.

A node with ``latency_s`` (a whole number of steps) answers its tick at once and works in the background;
what it makes is published at round 0 of the step ``latency_s`` later, where the clock ticks it again. So a
detector or a planner that takes simulated time also takes its wall time alongside the other nodes.
"""

from __future__ import annotations

import json
import queue
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from swarmbus.contract.errors import SwarmbusError
from swarmbus.runtime.bus import Bus, sys_key
from swarmbus.runtime.schedule import rate_due

MAX_ROUNDS = 64


@dataclass
class Participant:
    """A node as the clock sees it: the topics it reads and its tick rate."""

    inputs: tuple[str, ...]
    rate_hz: float
    reactive: bool = True


class NodeHang(SwarmbusError):
    """A node did not answer a tick within the per-node wall-time limit."""


class SimClock:
    """Drives the ``sim`` clock over the bus; ``participants`` may change while it runs (restarts)."""

    def __init__(self, bus: Bus, step_s: float, node_timeout_s: float) -> None:
        self.bus = bus
        self.step_s = step_s
        self.node_timeout_s = node_timeout_s
        self.participants: dict[str, Participant] = {}
        self.sent: Counter[str] = Counter()
        self.step = 0
        #: Step -> nodes that publish, at its round 0, what they made at an earlier tick.
        self._releases: dict[int, set[str]] = {}
        self._done: queue.Queue[dict] = queue.Queue()
        bus.subscribe(sys_key(bus.rig, "done"), self._on_done)

    def _on_done(self, sample: Any) -> None:
        """Queue a node's answer; anything that is not a well-formed answer is ignored."""
        try:
            done = json.loads(sample.payload.to_bytes())
            if not isinstance(done, dict):
                return
            done["step"], done["round"], done["node"] = int(done["step"]), int(done["round"]), str(done["node"])
            done["published"] = {str(t): int(n) for t, n in done.get("published", {}).items()}
        except (ValueError, TypeError, KeyError, AttributeError):
            return
        self._done.put(done)

    @property
    def now_ns(self) -> int:
        return round(self.step * self.step_s * 1e9)

    def run(self, duration_s: float | None, should_stop: Callable[[], bool], alive: Callable[[str], bool],
            on_step: Callable[[float], None] = lambda t: None) -> None:
        """Step until ``duration_s`` of simulated time has passed or ``should_stop`` says so."""
        while not should_stop():
            if duration_s is not None and self.step * self.step_s >= duration_s - 1e-9:
                return
            self._run_step(alive)
            on_step(self.step * self.step_s)
            self.step += 1

    def _run_step(self, alive: Callable[[str], bool]) -> None:
        releasing = self._releases.pop(self.step, set())
        rate_due_now = {n for n, p in self.participants.items() if rate_due(self.step, self.step_s, p.rate_hz)}
        due = [n for n in self.participants if n in rate_due_now or n in releasing]
        for rnd in range(MAX_ROUNDS):
            if not due:
                return
            for name in due:
                tick = {"step": self.step, "round": rnd, "now_ns": self.now_ns, "rate_due": name in rate_due_now,
                        "expect": {t: self.sent[t] for t in self.participants[name].inputs if t in self.sent}}
                self.bus.put(sys_key(self.bus.rig, "tick", name), json.dumps(tick).encode())
            published = self._collect(set(due), rnd, alive)
            self.sent.update(published)
            fresh = {t for t, n in published.items() if n}
            due = [n for n, p in self.participants.items() if p.reactive and fresh.intersection(p.inputs)]
            rate_due_now = set()
        raise SwarmbusError(f"sim clock: messages still flowing after {MAX_ROUNDS} rounds at t = "
                            f"{self.step * self.step_s:.3f} s; some nodes answer each other's messages in a loop. "
                            f"Make one of them publish only on its tick.")

    def _collect(self, waiting: set[str], rnd: int, alive: Callable[[str], bool]) -> Counter[str]:
        published: Counter[str] = Counter()
        deadline = time.monotonic() + self.node_timeout_s
        while waiting:
            try:
                done = self._done.get(timeout=0.05)
            except queue.Empty:
                waiting = {n for n in waiting if alive(n)}
                if time.monotonic() > deadline and waiting:
                    names = ", ".join(sorted(waiting))
                    raise NodeHang(f"sim clock: node(s) {names} did not answer the tick at t = "
                                   f"{self.step * self.step_s:.3f} s within {self.node_timeout_s:g} s of wall time "
                                   f"([clock] node_timeout_s); the node hangs or is far too slow.") from None
                continue
            if done["step"] == self.step and done["round"] == rnd and done["node"] in waiting:
                waiting.discard(done["node"])
                published.update(done["published"])
                if done.get("release_step") is not None:
                    self._releases.setdefault(int(done["release_step"]), set()).add(done["node"])
        return published
