"""The host: runs one machine's share of a profile, each node in its own process, and supervises them.

It opens the host's hub session, starts the recorder and the nodes, waits until every node is ready, drives
the sim clock or lets the nodes run on the wall clock, applies the crash policy, and on stop (duration over,
a node's request, Ctrl-C or SIGTERM) ends every node within two seconds and finalises the recording.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import IO, Any, Protocol

from rich.console import Console
from rich.markup import escape

from swarmbus import __version__
from swarmbus.config.profile import NodeSpec, Profile
from swarmbus.config.registry import registry
from swarmbus.config.zenoh import host_hub_settings, local_endpoint
from swarmbus.contract.errors import SwarmbusError
from swarmbus.runtime.auth import resolve_usrpwd
from swarmbus.runtime.bus import Bus, check_port_free, data_key, open_session, sys_key
from swarmbus.runtime.clock import Participant, SimClock
from swarmbus.runtime.estop import EstopKeeper
from swarmbus.runtime.interrupt import InterruptGuard
from swarmbus.runtime.metadata import git_revision
from swarmbus.runtime.node import TERM_EXIT_S
from swarmbus.runtime.presence import HostPresence

#: Seconds a node group gets to finish after the end message, and again after SIGTERM; two groups stay < 2 s.
STOP_GRACE_S = 0.5
TERM_GRACE_S = 0.3
#: Longest wait for the recorder to write what is still arriving when a run ends normally.
RECORDER_DRAIN_MAX_S = 60.0
READY_TIMEOUT_S = 60.0
#: The node name of the run's recorder, which the host starts itself (the profile's nodes may not use it).
RECORDER_NODE = "recorder"


def recorder_plugin(record_table: dict[str, Any]) -> str:
    """The recorder plugin of a run: ``[record] plugin``, else the one installed plugin of kind ``recorder``."""
    if "plugin" in record_table:
        return str(record_table["plugin"])
    found = sorted(n for n, p in registry().plugins.items() if p.kind == "recorder")
    if len(found) != 1:
        raise SwarmbusError(f"no single recorder plugin is installed (found: {', '.join(found) or 'none'}); name one "
                            f"with [record] plugin = \"...\" (`swarmbus plugins --kind recorder` lists them).")
    return found[0]


@dataclass
class NodeProcess:
    """One node's process and what the host knows of it."""

    spec: NodeSpec
    runtime_spec: dict[str, Any]
    log_path: Path
    proc: subprocess.Popen[bytes] | None = None
    state: str = "starting"
    restarts: int = 0
    restart_at: float | None = None
    ready: threading.Event = field(default_factory=threading.Event)
    crash_traceback: str = ""
    msg_times: deque[float] = field(default_factory=lambda: deque(maxlen=400))
    last_msg: float | None = None
    log_file: IO[bytes] | None = None

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def rate_hz(self, now: float) -> float:
        recent = [t for t in self.msg_times if now - t <= 2.0]
        return len(recent) / 2.0


@dataclass
class RunResult:
    """What a run did: why it stopped, where it recorded, what each topic carried."""

    exit_code: int
    reason: str
    record_path: Path | None
    topic_counts: dict[str, int]
    sim_time_s: float | None
    wall_time_s: float
    log_dir: Path
    failures: list[str] = field(default_factory=list)
    #: Wall seconds from the start of the run until every node was ready (None if they never were).
    ready_after_s: float | None = None
    #: Messages the nodes dropped at their decode boundary: {node, topic, sender, count, error, last} each.
    dropped: list[dict[str, Any]] = field(default_factory=list)

    def dropped_lines(self) -> list[str]:
        """One line per (node, topic, sender) that dropped messages, for the run's outcome."""
        return dropped_lines(self.dropped)


def dropped_lines(drops: list[dict[str, Any]]) -> list[str]:
    """``node: N dropped on 'topic' from SENDER (last NODE:SEQ: error)`` per entry, largest first."""
    return [f"{d['node']}: {d['count']} dropped on '{d['topic']}' from {d['sender']} (last {d['last']}: {d['error']})"
            for d in sorted(drops, key=lambda d: (-int(d["count"]), d["node"], d["topic"], d["sender"]))]


class Monitor(Protocol):
    """What shows a running host to a person (the CLI's live table or progress bar); the host calls it."""

    def start(self, host: Host) -> None: ...

    def update(self, host: Host, sim_time_s: float | None) -> None:
        """Called every few hundred milliseconds; ``sim_time_s`` is None under the wall clock."""

    def stop(self) -> None: ...


#: Before the nodes start: ``(hub settings, hub session, should_stop)``; raises SwarmbusError to refuse the run.
BeforeNodes = Callable[[dict[str, Any], Any, Callable[[], bool]], None]


#: Every node is a process of its own and the nodes run side by side, so the libraries' own thread pools
#: (OpenCV, OpenMP, BLAS) get one thread each: more would only contend for the same cores (and spin while
#: idle). A variable already set in the environment wins.
NODE_THREAD_LIMITS = {"OPENCV_FOR_THREADS_NUM": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                      "MKL_NUM_THREADS": "1"}


class Host:
    """Runs and supervises the nodes of one host of a profile."""

    def __init__(self, profile: Profile, host: str | None = None, duration_s: float | None = None,
                 record: str | Path | None = None, debug: bool = False, console: Console | None = None,
                 port: int | None = None, monitor: Monitor | None = None,
                 extra_metadata: dict[str, Any] | None = None, started_at: float | None = None,
                 before_nodes: BeforeNodes | None = None) -> None:
        self.profile = profile
        self.host = host
        self.debug = debug
        self.console = console or Console(stderr=True)
        self.monitor = monitor
        self.before_nodes = before_nodes
        self.clock_cfg = profile.clock
        self.duration_s = duration_s if duration_s is not None else self.clock_cfg.get("duration_s")
        self.nodes: dict[str, NodeProcess] = {}
        self.stop_reason: str | None = None
        self.failures: list[str] = []
        self.topic_counts: Counter[str] = Counter()
        #: node -> its latest ``@sys/dropped`` report (cumulative counts per topic and sender).
        self.dropped: dict[str, list[dict[str, Any]]] = {}
        #: Nodes restarted under the sim clock that said ready; the clock admits them between two steps.
        self._joining: deque[tuple[str, dict[str, Any]]] = deque()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.extra_metadata = extra_metadata or {}
        self._world_data: dict[str, Any] | None = None
        self.ready_after_s: float | None = None
        self.started_at = started_at
        self._select_nodes()
        self.settings, self.credentials = resolve_usrpwd(host_hub_settings(profile, host, port), profile.base_dir,
                                                         f"{profile.path}: [zenoh]")
        self.record_path = self._record_path(record)
        stem = self.record_path.with_suffix("") if self.record_path else Path("runs") / self._run_name()
        self.log_dir = Path(f"{stem}.logs")

    # --- set-up -------------------------------------------------------------------------------------------
    def _select_nodes(self) -> None:
        hosts = self.profile.hosts
        if self.host is not None and hosts and self.host not in hosts:
            raise SwarmbusError(f"{self.profile.path}: --host {self.host!r} is not defined; defined hosts: "
                                f"{', '.join(sorted(hosts))}.")
        self.specs = self.profile.nodes_on(self.host)  # without --host, every node of every host runs here
        if self.host is not None and self.clock_cfg["mode"] == "sim" and len(self.specs) < len(self.profile.nodes):
            raise SwarmbusError(f"{self.profile.path}: --host {self.host!r} with [clock] mode = \"sim\": the sim clock "
                                f"steps every node from one host, so it cannot be split across machines. Run "
                                f"without --host (all nodes here), or set [clock] mode = \"wall\" for a real rig.")
        if not self.specs:
            raise SwarmbusError(f"{self.profile.path}: no node runs on host {self.host!r}; nodes name their host "
                                f"with host = \"...\" in [nodes.NAME].")

    def _run_name(self) -> str:
        return f"{self.profile.rig}-{datetime.now().strftime('%Y%m%d-%H%M%S')}"

    def _record_path(self, record: str | Path | None) -> Path | None:
        table = self.profile.record
        if record is None and not (table.get("enabled", True) and self.profile.host_table(self.host).get("record", True)):
            return None
        if record is not None:
            return Path(record)
        template = table.get("path", "runs/{rig}-{time}.mcap")
        path = Path(template.format(rig=self.profile.rig, time=datetime.now().strftime("%Y%m%d-%H%M%S"),
                                    seed=self.profile.seed, host=self.host or "local"))
        return path if path.is_absolute() else Path.cwd() / path

    def metadata(self) -> dict[str, dict[str, Any]]:
        """The MCAP metadata that makes a run explain itself."""
        reg = registry()
        used = sorted({n.plugin for n in self.specs})
        plugins = {name: f"{reg.plugins[name].distribution} {reg.plugins[name].version}" for name in used}
        profile = {k: v for k, v in self.profile.data.items() if not k.startswith("_")}
        return {
            "profile": {"path": str(self.profile.path), "resolved": json.dumps(profile, sort_keys=True)},
            "run": {"swarmbus": __version__, "git": git_revision(), "seed": str(self.profile.seed),
                    "rig": self.profile.rig, "host": self.host or "local", "clock": self.clock_cfg["mode"],
                    "started": datetime.now().astimezone().isoformat(), "python": sys.version.split()[0],
                    **{k: str(v) for k, v in self.extra_metadata.items()}},
            "plugins": plugins,
        }

    def presence_info(self) -> dict[str, Any]:
        """What this host's ping queryable answers: wall time, versions, nodes and endpoints."""
        return {"host": self.host or "local", "rig": self.profile.rig, "wall_ns": time.time_ns(),
                "swarmbus": __version__, "python": sys.version.split()[0], "hostname": socket.gethostname(),
                "pid": os.getpid(), "clock": self.clock_cfg["mode"], "plugins": registry().plugin_versions(),
                "nodes": {n: {"plugin": p.spec.plugin, "state": p.state} for n, p in list(self.nodes.items())},
                "expected": [s.name for s in self.specs],
                "dropped": self.dropped_entries(),
                "listen": list(self.settings.get("listen", {}).get("endpoints", [])),
                "connect": list(self.settings.get("connect", {}).get("endpoints", []))}

    def presence_on(self, session: Any) -> HostPresence:
        """This host's presence on its hub session: its token, ping answers and word of the other hosts."""
        return HostPresence(session, self.profile.rig, self.host or "local", self.presence_info, self.console.print,
                            lambda other: [n.name for n in self.profile.nodes_on(other)])

    def _runtime_spec(self, spec: NodeSpec, hub: str) -> dict[str, Any]:
        if self._world_data is None and "world" in self.profile.data:
            self._world_data = self.profile.world().to_dict()
        return {"name": spec.name, "plugin": spec.plugin, "entry_point": registry().plugins[spec.plugin].entry_point,
                "params": spec.params, "rate_hz": spec.rate_hz, "rig": self.profile.rig, "seed": self.profile.seed,
                "clock": self.clock_cfg, "hub": hub, "world": self._world_data, "debug": self.debug, "nice": spec.nice,
                "latency_s": spec.latency_s, "host": self.host or "local", "hub_auth": self.credentials}

    # --- process management -------------------------------------------------------------------------------
    def _spawn(self, np_: NodeProcess) -> None:
        np_.log_path.parent.mkdir(parents=True, exist_ok=True)
        if np_.log_file is None:
            np_.log_file = open(np_.log_path, "wb")  # noqa: SIM115 - one per run, kept across restarts
        env = {**NODE_THREAD_LIMITS, **os.environ, "PYTHONUNBUFFERED": "1", "NB_LEAK_WARNINGS": "0"}
        np_.proc = subprocess.Popen([sys.executable, "-m", "swarmbus.runtime.node"], stdin=subprocess.PIPE,
                                    stdout=np_.log_file, stderr=np_.log_file, env=env, start_new_session=True)
        assert np_.proc.stdin is not None
        np_.proc.stdin.write(json.dumps(np_.runtime_spec).encode())
        np_.proc.stdin.close()
        np_.state = "starting"
        np_.ready.clear()

    def _log_tail(self, np_: NodeProcess, lines: int = 40) -> str:
        try:
            return "\n".join(np_.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def _on_ready(self, sample: Any) -> None:
        hello = _json_object(sample)
        np_ = self.nodes.get(str(hello.get("node")))
        if np_ is None or np_.ready.is_set():
            return
        if self.clock is not None and not np_.runtime_spec.get("raw"):
            if self._started:  # a restarted node joins between two steps, from the totals sent so far
                self._joining.append((np_.spec.name, hello))
                return
            self._admit(np_.spec.name, hello)
        np_.ready.set()
        np_.state = "running"
        if self._started:
            self._go([np_.spec.name])

    def _admit(self, name: str, hello: dict[str, Any]) -> None:
        assert self.clock is not None
        self.clock.participants[name] = Participant(tuple(hello["inputs"]), float(hello["rate_hz"]),
                                                    bool(hello.get("reactive", True)))

    def _admit_joining(self) -> None:
        """Between two sim steps: admit restarted nodes, telling each what its inputs carried before it joined.

        Every message counted in the clock's totals was published before the last step ended, and reached
        the node (if at all) before the go that follows it on the same link, so the node skips those and
        waits for exactly the messages sent from now on.
        """
        assert self.clock is not None
        while self._joining:
            name, hello = self._joining.popleft()
            np_ = self.nodes[name]
            if not np_.alive or np_.ready.is_set():
                continue
            self._admit(name, hello)
            baseline = {t: self.clock.sent[t] for t in hello["inputs"]}
            np_.ready.set()
            np_.state = "running"
            self._go([name], baseline)
            self.console.print(f"[yellow]{escape(name)} rejoined the sim clock at t = "
                               f"{self.clock.step * self.clock.step_s:.3f} s[/yellow]")

    def _go(self, names: list[str], baseline: dict[str, int] | None = None) -> None:
        self.bus.put(sys_key(self.profile.rig, "go"), json.dumps({"nodes": names, "baseline": baseline or {}}).encode())

    def _on_crash(self, sample: Any) -> None:
        info = _json_object(sample)
        np_ = self.nodes.get(str(info.get("node")))
        if np_ is not None:
            np_.crash_traceback = str(info.get("traceback", ""))

    def _on_stop_request(self, sample: Any) -> None:
        info = _json_object(sample)
        if "node" in info:
            self.request_stop(f"{info['node']}: {info.get('reason', '')}")

    def _on_dropped(self, sample: Any) -> None:
        report = _json_object(sample)
        node, drops = report.get("node"), report.get("drops")
        if isinstance(node, str) and isinstance(drops, list):
            with self._lock:
                self.dropped[node] = [d for d in drops if isinstance(d, dict)]

    def dropped_entries(self) -> list[dict[str, Any]]:
        """Every (node, topic, sender) with messages dropped so far."""
        with self._lock:
            return [{"node": n, **d} for n, drops in self.dropped.items() for d in drops]

    def _on_data(self, sample: Any) -> None:
        topic = str(sample.key_expr).removeprefix(f"swarmbus/{self.profile.rig}/")
        now = time.monotonic()
        with self._lock:
            self.topic_counts[topic] += 1
        att = sample.attachment
        if att is not None:
            np_ = self.nodes.get(att.to_bytes().split(b":", 1)[0].decode(errors="replace"))
            if np_ is not None:
                np_.msg_times.append(now)
                np_.last_msg = now

    def request_stop(self, reason: str) -> None:
        if self.stop_reason is None:
            self.stop_reason = reason
        self._stop.set()

    def _supervise(self) -> None:
        """Notice crashed nodes and apply the profile's policy."""
        policy = self.profile.policy
        for np_ in self.nodes.values():
            if np_.state == "restarting" and np_.restart_at is not None and time.monotonic() >= np_.restart_at:
                np_.restart_at = None
                if np_.runtime_spec.get("raw") and _has_param(np_.spec.plugin, "continue_run"):
                    np_.runtime_spec["params"] = {**np_.runtime_spec["params"], "continue_run": True}
                self._spawn(np_)
                continue
            if np_.state not in ("running", "starting") or np_.proc is None or np_.proc.poll() is None:
                continue
            code = np_.proc.returncode
            tb = np_.crash_traceback or self._log_tail(np_)
            if self.clock is not None:
                self.clock.participants.pop(np_.spec.name, None)
            np_.state = "crashed"
            what = f"node {np_.spec.name!r} (plugin {np_.spec.plugin}) crashed with exit code {code}"
            self.console.print(f"[red]{escape(what)}[/red]:\n{escape(_indent(tb))}")
            np_.crash_traceback = ""
            if policy["on_crash"] == "restart" and np_.restarts < int(policy["max_restarts"]):
                delay = float(policy["backoff_s"]) * 2 ** np_.restarts
                np_.restarts += 1
                np_.state = "restarting"
                np_.restart_at = time.monotonic() + delay
                self.console.print(f"[yellow]restarting {np_.spec.name!r} in {delay:.1f} s "
                                   f"(restart {np_.restarts} of {policy['max_restarts']})[/yellow]")
            else:
                self.failures.append(what)
                self.request_stop(f"{what}; policy on_crash = {policy['on_crash']!r}")

    # --- the run ------------------------------------------------------------------------------------------
    def run(self) -> RunResult:
        t0 = time.monotonic()
        for ep in self.settings.get("listen", {}).get("endpoints", []):
            check_port_free(ep, f"{self.profile.path}: [zenoh] listen.endpoints")
        hub = local_endpoint(self.settings)
        session = open_session(self.settings, where=f"{self.profile.path}: [zenoh]")
        self.bus = Bus(session, self.profile.rig)
        self.presence = self.presence_on(session)
        self.estop = EstopKeeper(session, self.profile.rig, self.host or "local", self.console.print)
        self.clock: SimClock | None = None
        self._started = False
        if self.clock_cfg["mode"] == "sim":
            self.clock = SimClock(self.bus, float(self.clock_cfg["step_s"]), float(self.clock_cfg["node_timeout_s"]))
        rig = self.profile.rig
        self.bus.subscribe(sys_key(rig, "ready"), self._on_ready)
        self.bus.subscribe(sys_key(rig, "crash"), self._on_crash)
        self.bus.subscribe(sys_key(rig, "stop"), self._on_stop_request)
        self.bus.subscribe(sys_key(rig, "dropped"), self._on_dropped)
        if self.clock is None:  # under the sim clock the done reports count every message; no copy needed here
            self.bus.subscribe(data_key(rig, "**"), self._on_data)
        exit_code = 0
        with InterruptGuard(lambda: self.request_stop("interrupted"), self._end_nodes_now, self.console.print):
            try:
                if self.before_nodes is not None:
                    self.before_nodes(self.settings, session, lambda: self.stop_reason is not None)
                self._create_nodes(hub)
                for np_ in self.nodes.values():
                    self._spawn(np_)
                self._wait_ready()
                self.ready_after_s = time.monotonic() - (self.started_at or t0)
                self._started = True
                self._go([n for n, p in self.nodes.items() if p.ready.is_set()])
                if self.clock is not None:
                    self._run_sim()
                else:
                    self._run_wall()
            except SwarmbusError as exc:
                if self.stop_reason != "interrupted":  # Ctrl-C during start-up is an interruption (130), not a failure
                    self.failures.append(str(exc))
                    self.request_stop(str(exc))
            finally:
                self._shutdown()
                self.presence.close()
                self.estop.close()
                self.bus.close()
                session.close()
        if self.failures:
            exit_code = 1
        elif self.stop_reason == "interrupted":
            exit_code = 130
        sim_t = self.clock.step * self.clock.step_s if self.clock else None
        counts = dict(self.clock.sent) if self.clock is not None else dict(self.topic_counts)
        return RunResult(exit_code, self.stop_reason or "finished", self.record_path, counts,
                         sim_t, time.monotonic() - t0, self.log_dir, self.failures, self.ready_after_s,
                         self.dropped_entries())

    def _create_nodes(self, hub: str) -> None:
        if self.record_path is not None:
            table = self.profile.record
            params = {"path": str(self.record_path), "metadata": self.metadata(), "schemas": registry().topic_schemas(),
                      **{k: table[k] for k in ("chunk_size", "compression") if k in table}}
            spec = NodeSpec(RECORDER_NODE, recorder_plugin(table), params, 0.0, self.host or "local")
            rs = self._runtime_spec(spec, hub)
            rs["raw"] = True
            self.nodes["recorder"] = NodeProcess(spec, rs, self.log_dir / "recorder.log")
        for spec in self.specs:
            self.nodes[spec.name] = NodeProcess(spec, self._runtime_spec(spec, hub), self.log_dir / f"{spec.name}.log")
            if spec.latency_s and self.clock is None:
                self.console.print(f"[yellow]nodes.{spec.name}.latency_s applies under the sim clock only; on the "
                                   f"wall clock the node's real processing time is its latency.[/yellow]")

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not all(n.ready.is_set() for n in self.nodes.values()):
            if self._stop.is_set():
                raise SwarmbusError(self.stop_reason or "stopped before start")
            for np_ in self.nodes.values():
                if not np_.ready.is_set() and np_.proc is not None and np_.proc.poll() is not None:
                    raise SwarmbusError(self._start_failure(np_))
            if time.monotonic() > deadline:
                late = ", ".join(n for n, p in self.nodes.items() if not p.ready.is_set())
                raise SwarmbusError(f"node(s) {late} did not become ready within {READY_TIMEOUT_S:g} s; "
                                    f"see their logs in {self.log_dir}.")
            time.sleep(0.01)

    def _start_failure(self, np_: NodeProcess) -> str:
        tb = (np_.crash_traceback or self._log_tail(np_)).strip().splitlines()
        last = tb[-1] if tb else "no output"
        detail = f"\n{_indent(chr(10).join(tb))}" if self.debug else f" Full traceback in {np_.log_path}."
        return (f"node {np_.spec.name!r} (plugin {np_.spec.plugin}) failed at start: {last}.{detail}")

    def _run_sim(self) -> None:
        assert self.clock is not None
        last_update = 0.0

        def on_step(t: float) -> None:
            nonlocal last_update
            if self._joining:
                self._admit_joining()
            # A node restarting holds the clock: it rejoins at the step where it left, so the simulated
            # world does not run on without it (a restart costs wall time, never simulated time).
            if any(p.state == "running" and not p.alive for p in self.nodes.values()):
                self._supervise()  # a crash is handled before the next step, not up to 0.1 s later
            while any(p.state in ("restarting", "starting") for p in self.nodes.values()) and not self._stop.is_set():
                self._supervise()
                if self._joining:
                    self._admit_joining()
                if self._stop.wait(0.02):
                    break
            if time.monotonic() - last_update > 0.1:
                last_update = time.monotonic()
                self._supervise()
                if self.monitor is not None:
                    self.monitor.update(self, t)

        if self.monitor is not None:
            self.monitor.start(self)
        try:
            self.clock.run(self.duration_s, self._stop.is_set,
                           lambda n: self.nodes[n].alive or self.nodes[n].state == "restarting", on_step)
        finally:
            if self.monitor is not None:
                self.monitor.stop()
        if self.stop_reason is None:
            self.stop_reason = f"duration of {self.duration_s:g} s simulated"

    def _run_wall(self) -> None:
        t_end = time.monotonic() + self.duration_s if self.duration_s else None
        if self.monitor is not None:
            self.monitor.start(self)
        try:
            while not self._stop.wait(0.05):
                self._supervise()
                if self.monitor is not None:
                    self.monitor.update(self, None)
                if t_end is not None and time.monotonic() >= t_end:
                    self.stop_reason = f"duration of {self.duration_s:g} s elapsed"
                    break
        finally:
            if self.monitor is not None:
                self.monitor.stop()

    def _shutdown(self) -> None:
        """End every node: ask, then SIGTERM, then SIGKILL; the recorder last.

        On Ctrl-C or SIGTERM each group gets ``STOP_GRACE_S``, so everything ends within 2 s. On a normal end
        the recorder may take as long as messages still reach it (it stops itself half a second after the
        last one), so a run never loses the tail of its recording.
        """
        with self._lock:
            expect = dict(self.topic_counts)
        if self.clock is not None:
            expect = {t: max(n, expect.get(t, 0)) for t, n in self.clock.sent.items()}
        self.bus.put(sys_key(self.profile.rig, "end"), json.dumps({"expect": expect, "host": self.host or "local"}).encode())
        others = [p for n, p in self.nodes.items() if n != RECORDER_NODE]
        recorder = [p for n, p in self.nodes.items() if n == RECORDER_NODE]
        interrupted = self.stop_reason == "interrupted"
        recorder_grace = STOP_GRACE_S if interrupted else RECORDER_DRAIN_MAX_S
        for group, grace in ((others, STOP_GRACE_S), (recorder, recorder_grace)):
            _wait_exit(group, grace)
            for np_ in group:
                if np_.alive:
                    np_.proc.send_signal(signal.SIGTERM)  # type: ignore[union-attr]
            _wait_exit(group, TERM_GRACE_S)
            for np_ in group:
                if np_.alive:
                    np_.proc.kill()  # type: ignore[union-attr]
                    np_.proc.wait()  # type: ignore[union-attr]
        for np_ in self.nodes.values():
            if np_.state in ("running", "starting"):
                np_.state = "stopped"
            if np_.log_file is not None:
                np_.log_file.close()

    def _end_nodes_now(self) -> None:
        """SIGTERM to every node still running, SIGKILL to any left after its cleanup time (for a forced end)."""
        running = [p for p in list(self.nodes.values()) if p.alive]
        for np_ in running:
            with contextlib.suppress(ProcessLookupError):
                np_.proc.send_signal(signal.SIGTERM)  # type: ignore[union-attr]
        _wait_exit(running, TERM_EXIT_S + 0.5)
        for np_ in running:
            if np_.alive:
                np_.proc.kill()  # type: ignore[union-attr]


def _has_param(plugin: str, name: str) -> bool:
    """Whether a plugin has a parameter ``name`` (a restarted recorder continues its file only if it can)."""
    import dataclasses

    params = getattr(registry().plugins[plugin].cls, "Params", None)
    return params is not None and name in {f.name for f in dataclasses.fields(params)}


def _json_object(sample: Any) -> dict[str, Any]:
    """A control message's JSON object; {} for anything else (any local process may put on ``@sys``)."""
    try:
        obj = json.loads(sample.payload.to_bytes())
    except ValueError:
        return {}
    return obj if isinstance(obj, dict) else {}


def _wait_exit(group: list[NodeProcess], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while any(p.alive for p in group) and time.monotonic() < deadline:
        time.sleep(0.01)


def _indent(text: str) -> str:
    return "\n".join("    " + line for line in text.splitlines())
