"""The node process: one plugin instance on its own Zenoh session, driven by the wall or the sim clock.

The host starts ``python -m swarmbus.runtime.node`` with the node's resolved spec as JSON on stdin. The node
subscribes its input topics, announces itself on ``@sys/ready`` and then either runs at its rate in real
time (``wall``) or answers the host's clock ticks (``sim``): at each tick it is due, it waits until it holds
every message the tick says was sent on its inputs, hands them to the plugin in a fixed order, calls
``on_tick`` when its rate is due, and reports what it published.
"""

from __future__ import annotations

import contextlib
import ctypes
import faulthandler
import json
import logging
import os
import queue
import signal
import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import msgspec

from swarmbus.config.registry import registry
from swarmbus.config.zenoh import node_settings
from swarmbus.contract.messages import TOPICS, decoder_for, encode, fill_header
from swarmbus.contract.params import build_params
from swarmbus.runtime.auth import with_credentials
from swarmbus.runtime.bus import Bus, data_key, open_session, sys_key
from swarmbus.runtime.dropped import DROPPED_TOPIC, DropCounter, dropped_record, sender_of
from swarmbus.runtime.estop import EstopState, estop_key, query_estop
from swarmbus.runtime.presence import declare_node
from swarmbus.runtime.schedule import take_expected

#: After SIGTERM a node exits by force if its cleanup has not finished within this many seconds.
TERM_EXIT_S = 1
#: A raw node (the recorder) ending its drain gives up after this long without a new message.
RAW_DRAIN_IDLE_S = 0.5


class NodeStopped(Exception):
    """Raised inside the node loop when the host asks the node to stop."""


def _prctl(option: int, value: int | bytes) -> None:
    """Linux's prctl(2); a no-op where libc cannot be loaded."""
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(option, value)


def _die_with_parent() -> None:
    """Ask Linux to send SIGTERM to this process when its host dies, even by SIGKILL."""
    _prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _name_process(name: str) -> None:
    """Name the process after its node (``top`` and ``ps -o comm`` show ``sb:planner``); 15 bytes at most."""
    _prctl(15, f"sb:{name}".encode()[:15])  # PR_SET_NAME


class NodeRuntime:
    """Implements :class:`swarmbus.contract.plugin.Node` for one plugin instance over the bus."""

    def __init__(self, spec: dict[str, Any]) -> None:
        self.spec = spec
        self.name: str = spec["name"]
        self.rig: str = spec["rig"]
        self.seed: int = int(spec.get("seed", 0))
        self.clock_mode: str = spec["clock"]["mode"]
        self.log = logging.getLogger(f"swarmbus.{self.name}")
        self._now_ns = 0
        self._seq = 0
        self._world: Any = None
        self._published: Counter[str] = Counter()
        #: A node with latency_s: messages made in the background, as (release step, topic, payload, attachment).
        self._outbox: list[tuple[int, str, bytes, bytes]] = []
        self._outbox_step: int | None = None
        #: Arrivals as (topic or "@tick"/"@go", payload, receipt ns, the sender's "node:seq" attachment).
        self._queue: queue.Queue[tuple[str, Any, int, str]] = queue.Queue()
        self._drops = DropCounter()
        #: Under the sim clock, messages sent per topic before a restarted node joined (the host's go says).
        self._baseline: dict[str, int] = {}
        self._stop = threading.Event()
        self._end_expect: dict[str, int] = {}
        info = registry(only=(spec["entry_point"],) if spec.get("entry_point") else None).plugin(spec["plugin"])
        self.cls = info.cls
        self.params = build_params(self.cls, spec.get("params", {}), where=f"nodes.{self.name}.params")
        rate = spec.get("rate_hz")
        self.rate_hz = float(self.cls.default_rate_hz if rate is None else rate)
        self.inputs: tuple[str, ...] = tuple(spec.get("inputs") or self.cls.inputs)
        topics = {**TOPICS, **registry(only=(spec["entry_point"],) if spec.get("entry_point") else None).topics}
        self._decoders = {t: decoder_for(topics.get(t)) for t in self.inputs}
        #: A raw node (the recorder) validates every known topic, so that it can mark what others drop.
        self._raw_decoders = {t: decoder_for(tp) for t, tp in topics.items()} if self.cls.wants_raw else {}
        self._any_json = decoder_for(None)
        self.bus: Bus | None = None
        self.plugin: Any = None

    # --- the Node protocol offered to plugins -------------------------------------------------------------
    @property
    def world(self) -> Any:
        if self._world is None and self.spec.get("world"):
            from swarmbus.config.world import world_from_dict

            data = self.spec["world"]
            self._world = world_from_dict(data, data.get("name", "world"), source="profile [world]")
        return self._world

    def now_ns(self) -> int:
        return self._now_ns if self.clock_mode == "sim" else time.time_ns()

    def publish(self, topic: str, msg: Any, parents: Sequence[Any] = ()) -> None:
        self._seq += 1
        fill_header(msg, self.name, self._seq, parents, time.time_ns() if self.clock_mode == "wall" else None)
        assert self.bus is not None
        payload, attachment = encode(msg), f"{self.name}:{self._seq}".encode()
        if self._outbox_step is not None:  # background work of a node with latency_s: published at that step
            self._outbox.append((self._outbox_step, topic, payload, attachment))
            return
        self.bus.put(data_key(self.rig, topic), payload, attachment=attachment)
        self._published[topic] += 1

    def request_stop(self, reason: str) -> None:
        assert self.bus is not None
        self.bus.put(sys_key(self.rig, "stop"), json.dumps({"node": self.name, "reason": reason}).encode())

    # --- running ------------------------------------------------------------------------------------------
    def run(self) -> int:
        settings = with_credentials(node_settings(self.spec["hub"]), self.spec.get("hub_auth"))
        session = open_session(settings, where=f"node {self.name}")
        try:
            self.bus = Bus(session, self.rig)
            self._token = declare_node(session, self.rig, self.spec.get("host", "local"), self.name)
            for topic in ("**",) if self.cls.wants_raw else self.inputs:
                self.bus.subscribe(data_key(self.rig, topic), self._on_data)
            self.bus.subscribe(sys_key(self.rig, "tick", self.name),
                               lambda s: self._queue.put(("@tick", s.payload.to_bytes(), 0, "")))
            self.bus.subscribe(sys_key(self.rig, "end"), self._on_end)
            self.bus.subscribe(sys_key(self.rig, "go"), self._on_go)
            self.bus.subscribe(estop_key(self.rig), lambda s: self._queue.put(("@estop", s.payload.to_bytes(), 0, "")))
            for topic in self.cls.outputs:
                self.bus.declare(data_key(self.rig, topic))
            for name in ("done", "ready", "crash", "stop", "dropped"):
                self.bus.declare(sys_key(self.rig, name))
            self.plugin = self.cls(self.params, self)
            try:
                self.plugin.start()
                latched = [s for s in query_estop(session, self.rig).values() if s.latched]
                if latched:  # the node (re)starts while a person holds the rig stopped
                    self.plugin.on_estop(True, max(latched, key=lambda s: s.wall_ns).reason)
                self._announce()
                if self.cls.wants_raw:
                    self._run_raw()
                elif self.clock_mode == "sim":
                    self._run_sim()
                else:
                    self._run_wall()
            finally:
                self.plugin.close()
            return 0
        except NodeStopped:
            return 0
        except Exception:
            tb = traceback.format_exc()
            sys.stderr.write(tb)
            sys.stderr.flush()
            if self.bus is not None:
                self.bus.put(sys_key(self.rig, "crash"), json.dumps({"node": self.name, "traceback": tb}).encode())
                time.sleep(0.05)
            return 1
        finally:
            if self.bus is not None:
                if self._drops.entries:  # the final counts, so the run's outcome has them all
                    with contextlib.suppress(Exception):
                        self.bus.put(sys_key(self.rig, "dropped"), self._drops.report(self.name))
                self.bus.close()
            session.close()

    def _on_data(self, sample: Any) -> None:
        topic = str(sample.key_expr).removeprefix(f"swarmbus/{self.rig}/")
        att = sample.attachment
        msg_id = sender_of(att.to_bytes() if att is not None else None)[1]
        self._queue.put((topic, sample.payload.to_bytes(), time.time_ns(), msg_id))

    def _on_go(self, sample: Any) -> None:
        try:
            go = json.loads(sample.payload.to_bytes())
            if self.name in go.get("nodes", ()):
                self._queue.put(("@go", {str(t): int(n) for t, n in go.get("baseline", {}).items()}, 0, ""))
        except (ValueError, TypeError, AttributeError):
            self.log.warning("ignored a malformed go message")

    def _on_end(self, sample: Any) -> None:
        try:
            end = json.loads(sample.payload.to_bytes())
            if end.get("host", self.spec.get("host", "local")) != self.spec.get("host", "local"):
                return  # another host of a distributed rig is ending; this node's host goes on
            self._end_expect = {str(t): int(n) for t, n in end.get("expect", {}).items()}
        except (ValueError, TypeError, AttributeError):
            pass
        self._stop.set()

    def _announce(self) -> None:
        """Say ready until the host answers ``go``; data that arrives meanwhile is kept for later."""
        assert self.bus is not None
        hello = json.dumps({"node": self.name, "inputs": list(self.inputs), "rate_hz": self.rate_hz,
                            "reactive": self.cls.reactive, "pid": os.getpid()}).encode()
        held: list[tuple[str, Any, int, str]] = []
        while not self._stop.is_set():
            self.bus.put(sys_key(self.rig, "ready"), hello)
            deadline = time.monotonic() + 0.1
            while (left := deadline - time.monotonic()) > 0:
                try:
                    item = self._queue.get(timeout=left)
                except queue.Empty:
                    break
                if item[0] == "@go":
                    self._baseline = item[1] or {}
                    # A node restarted under the sim clock: what it held was sent before it joined, and
                    # is counted in the baseline already; otherwise the held data is kept for later.
                    for it in held:
                        if not (self._baseline and self.clock_mode == "sim" and not it[0].startswith("@")):
                            self._queue.put(it)
                    return
                held.append(item)
        raise NodeStopped

    def _decode(self, topic: str, payload: bytes, msg_id: str) -> Any:
        """The message, validated against its topic's type; None (dropped, counted, logged) if it fails."""
        try:
            return self._decoders[topic].decode(payload)
        except (msgspec.DecodeError, KeyError) as exc:
            self._drop(topic, msg_id, exc)
            return None

    def _drop(self, topic: str, msg_id: str, exc: Exception) -> None:
        sender = msg_id.partition(":")[0] if ":" in msg_id else "?"
        line = self._drops.add(topic, sender, msg_id, f"{type(exc).__name__}: {exc}")
        if line is not None:
            self.log.warning("%s", line)
        self._report_drops()

    def _report_drops(self) -> None:
        """Send the drop counts to the host when they changed, at most once per period."""
        if self.bus is not None and self._drops.report_due():
            self.bus.put(sys_key(self.rig, "dropped"), self._drops.report(self.name))

    def _run_wall(self) -> None:
        period = 1.0 / self.rate_hz if self.rate_hz > 0 else None
        next_tick = time.monotonic()
        while not self._stop.is_set():
            timeout = 0.1 if period is None else max(0.0, next_tick - time.monotonic())
            try:
                topic, payload, _, msg_id = self._queue.get(timeout=min(timeout, 0.1))
                if topic == "@estop":
                    self._estop(payload)
                elif not topic.startswith("@") and (msg := self._decode(topic, payload, msg_id)) is not None:
                    self.plugin.on_message(topic, msg)
            except queue.Empty:
                self._report_drops()
            if period is not None and time.monotonic() >= next_tick:
                self.plugin.on_tick(time.time_ns())
                next_tick += period
                if next_tick < time.monotonic():  # fell behind: skip missed ticks rather than bursting
                    next_tick = time.monotonic() + period

    def _run_raw(self) -> None:
        """Hand every data message to the plugin; at the end, drain until all that was sent has arrived.

        The drain goes on as long as messages keep arriving (a recorder behind a burst must not lose its
        tail) and gives up after ``RAW_DRAIN_IDLE_S`` without one; the host's SIGTERM still ends it at once.
        """
        received: Counter[str] = Counter()
        last_arrival = time.monotonic()
        while True:
            if self._stop.is_set():
                complete = all(received[t] >= n for t, n in self._end_expect.items())
                if (complete or time.monotonic() - last_arrival > RAW_DRAIN_IDLE_S) and self._queue.empty():
                    return
            try:
                topic, payload, receipt_ns, msg_id = self._queue.get(timeout=0.05)
            except queue.Empty:
                self._report_drops()
                continue
            if not topic.startswith("@"):
                decoder = self._raw_decoders.get(topic, self._any_json)
                try:
                    decoder.decode(payload)
                    self.plugin.on_raw(topic, payload, receipt_ns)
                except msgspec.DecodeError as exc:  # kept as evidence on `dropped`, never as a bad `topic`
                    self._drop(topic, msg_id, exc)
                    error = f"{type(exc).__name__}: {exc}"
                    self.plugin.on_raw(DROPPED_TOPIC, dropped_record(topic, msg_id, error, payload, receipt_ns),
                                       receipt_ns)
                received[topic] += 1
                last_arrival = time.monotonic()

    def _run_sim(self) -> None:
        """Answer the clock's ticks; with ``latency_s``, work in the background and publish later (see clock)."""
        pending: list[tuple[str, bytes, str]] = []
        # A node restarted mid-run starts from what was sent before it joined (the host's go says).
        received: Counter[str] = Counter(self._baseline)
        delivered: Counter[str] = Counter(self._baseline)
        timeout_s = float(self.spec["clock"].get("node_timeout_s", 30.0))
        step_s = float(self.spec["clock"].get("step_s", 0.1))
        lag_steps = round(float(self.spec.get("latency_s", 0.0)) / step_s)
        worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="work") if lag_steps else None
        work: Future[None] | None = None
        try:
            while not self._stop.is_set():
                try:
                    topic, payload, _, msg_id = self._queue.get(timeout=0.1)
                except queue.Empty:
                    self._report_drops()
                    continue
                if topic == "@estop":
                    self._estop(payload)
                    continue
                if topic != "@tick":
                    if not topic.startswith("@"):
                        pending.append((topic, payload, msg_id))
                        received[topic] += 1
                    continue
                try:
                    tick = json.loads(payload)
                    expect = {str(t): int(n) for t, n in tick["expect"].items()}
                    int(tick["step"]), int(tick["round"]), int(tick["now_ns"]), bool(tick["rate_due"])
                except (ValueError, TypeError, KeyError, AttributeError) as exc:
                    self._drop("@sys/tick", "?", exc)
                    continue
                deadline = time.monotonic() + timeout_s
                while any(received[t] < expect.get(t, 0) for t in self.inputs):
                    left = deadline - time.monotonic()
                    if left <= 0 or self._stop.is_set():
                        missing = {t: expect.get(t, 0) - received[t] for t in self.inputs
                                   if received[t] < expect.get(t, 0)}
                        raise RuntimeError(f"node {self.name}: messages sent at step {tick['step']} never arrived: "
                                           f"{missing}")
                    try:
                        topic, payload, _, msg_id = self._queue.get(timeout=min(left, 0.1))
                    except queue.Empty:
                        continue
                    if topic == "@estop":
                        self._estop(payload)
                    elif not topic.startswith("@"):
                        pending.append((topic, payload, msg_id))
                        received[topic] += 1
                # Exactly the messages the tick counts; any that arrived early belong to a later tick.
                batch, pending = take_expected(pending, expect, delivered)
                if work is not None:
                    work.result()  # the background work of the last tick ends first (and raises what it raised)
                    work = None
                self._published = Counter()
                self._release(tick["step"])
                self._now_ns = int(tick["now_ns"])
                # A node that publishes only on its tick (reactive = False) takes in messages at once.
                background = worker is not None and (tick["rate_due"] or (batch and self.cls.reactive))
                if not background:
                    self._outbox_step = None
                    self._deliver(batch, tick["rate_due"])
                release_step = tick["step"] + lag_steps if background else None
                assert self.bus is not None
                done = {"node": self.name, "step": tick["step"], "round": tick["round"],
                        "published": self._published, "release_step": release_step}
                self.bus.put(sys_key(self.rig, "done"), json.dumps(done).encode())
                if background:  # after the answer: the work holds the GIL, the clock need not wait for it
                    assert worker is not None
                    self._outbox_step = release_step
                    work = worker.submit(self._deliver, batch, tick["rate_due"])
        finally:
            if worker is not None:
                if work is not None and work.done() and work.exception() is not None:
                    self.log.error("background work failed as the run ended: %r", work.exception())
                worker.shutdown(wait=False, cancel_futures=True)

    def _estop(self, payload: bytes) -> None:
        """Hand a change of the rig's emergency stop to the plugin (between messages, on the plugin's thread)."""
        state = EstopState.decode(payload)
        if state is not None:
            self.plugin.on_estop(state.latched, state.reason)

    def _deliver(self, batch: list[tuple[str, bytes, str]], rate_due: bool) -> None:
        """Hand a tick's messages to the plugin in a fixed order, then tick it if its rate is due.

        A message that fails to decode still counted towards the tick's totals (so nothing waits for it) and
        is dropped here.
        """
        decoded = ((topic, self._decode(topic, p, msg_id)) for topic, p, msg_id in batch)
        msgs = [(topic, msg) for topic, msg in decoded if msg is not None]
        msgs.sort(key=lambda tm: (getattr(tm[1], "stamp_ns", 0), tm[0], getattr(tm[1], "source", ""),
                                  getattr(tm[1], "seq", 0)))
        for topic, msg in msgs:
            self.plugin.on_message(topic, msg)
        if rate_due:
            self.plugin.on_tick(self._now_ns)

    def _release(self, step: int) -> None:
        """Publish what background work made for this step or earlier (a node with ``latency_s``)."""
        assert self.bus is not None
        keep = []
        for due_step, topic, payload, attachment in self._outbox:
            if due_step <= step:
                self.bus.put(data_key(self.rig, topic), payload, attachment=attachment)
                self._published[topic] += 1
            else:
                keep.append((due_step, topic, payload, attachment))
        self._outbox = keep


def _watch_parent() -> None:
    """Exit by force soon after the host dies, even when the main thread is stuck in a call that never returns.

    PR_SET_PDEATHSIG's SIGTERM is handled in the main thread, which a call into Zenoh (a put blocked on a
    dead link) can hold for seconds; this thread notices the new parent and arms faulthandler's native
    timer, which dumps every thread's stack into the node's log and ends the process without the GIL.
    """
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        faulthandler.dump_traceback_later(TERM_EXIT_S + 0.5, exit=True)
        os.kill(os.getpid(), signal.SIGTERM)  # the orderly stop, if the main thread is free to take it

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def main() -> None:
    """Entry point of a node process: read the spec from stdin and run until stopped."""
    _die_with_parent()
    _watch_parent()
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # `kill -USR1 PID` logs where a node is stuck
    spec = json.loads(sys.stdin.read())
    _name_process(spec["name"])
    if spec.get("nice"):
        os.nice(int(spec["nice"]))
    logging.basicConfig(level=logging.DEBUG if spec.get("debug") else logging.INFO,
                        format=f"%(asctime)s {spec['name']} %(levelname)s %(message)s")
    stop_requested = threading.Event()

    def on_term(signum: int, frame: Any) -> None:
        if stop_requested.is_set():
            return  # stopping already; a second SIGTERM (from the host, or an init reaping orphans) waits
        stop_requested.set()
        # Cleanup (closing the plugin, the recording, the session) gets a bounded time: a session whose
        # host died can block inside Zenoh with the GIL held, so the deadline is the kernel's SIGALRM, whose
        # default action ends the process whatever Python is doing. No orphan is left behind.
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(TERM_EXIT_S)
        raise NodeStopped

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the host, which stops the nodes in order
    try:
        runtime = NodeRuntime(spec)
    except Exception:
        sys.stderr.write(traceback.format_exc())
        sys.exit(3)
    prof_dir = os.environ.get("SWARMBUS_PROFILE_DIR")
    if prof_dir:
        import cProfile

        profiler = cProfile.Profile()
        code = profiler.runcall(runtime.run)
        profiler.dump_stats(os.path.join(prof_dir, f"{runtime.name}.prof"))
        sys.exit(code)
    sys.exit(runtime.run())


if __name__ == "__main__":
    main()
