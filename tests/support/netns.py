"""Two hosts on one Linux machine: a pair of network namespaces joined by a veth cable, for tests and benchmarks.

Each namespace has its own loopback (so both hubs listen on tcp/127.0.0.1:7447 as on two machines) and one
end of the cable with a private address that exists only inside the namespaces. Cutting the cable
(``link_down``) is a pulled network cable to both sides. Needs root and ``ip`` (iproute2). Every process
started through :meth:`NetnsPair.popen` is ended, and both namespaces deleted, on :meth:`close`.

``python tests/support/netns.py watch RIG TOPIC...`` (run inside a namespace) prints each message of the topics
as a JSON line ``{"t": receipt_ns, "topic": ..., "msg": ...}``, for a test to follow a running rig.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any


def unavailable() -> str:
    """Why namespaces cannot be made here, or an empty string when they can."""
    if sys.platform != "linux":
        return "network namespaces need Linux"
    if os.geteuid() != 0:
        return "making network namespaces needs root (run the tests as root, as CI does)"
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    probe = f"sbprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip()} (a container without CAP_SYS_ADMIN?)"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return ""


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


class NetnsPair:
    """Namespaces ``a`` and ``b`` with addresses ``addr_a``/``addr_b`` on a /24 that exists only inside them."""

    def __init__(self, tag: str | None = None, subnet: int | None = None) -> None:
        tag = tag or str(os.getpid() % 100000)
        self.ns_a, self.ns_b = f"sb{tag}a", f"sb{tag}b"
        self.veth_a, self.veth_b = f"sbv{tag}a", f"sbv{tag}b"
        octet = subnet if subnet is not None else 16 + os.getpid() % 200
        self.addr_a, self.addr_b = f"10.213.{octet}.1", f"10.213.{octet}.2"
        self.procs: list[subprocess.Popen[Any]] = []
        self._made: list[str] = []
        try:
            for ns in (self.ns_a, self.ns_b):
                _ip("netns", "add", ns)
                self._made.append(ns)
            _ip("link", "add", self.veth_a, "type", "veth", "peer", "name", self.veth_b)
            for ns, veth, addr in ((self.ns_a, self.veth_a, self.addr_a), (self.ns_b, self.veth_b, self.addr_b)):
                _ip("link", "set", veth, "netns", ns)
                _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", veth)
                _ip("-n", ns, "link", "set", veth, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
        except Exception:
            self.close()
            raise

    def __enter__(self) -> NetnsPair:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def ns(self, side: str) -> str:
        return self.ns_a if side == "a" else self.ns_b

    def popen(self, side: str, argv: list[str], **kwargs: Any) -> subprocess.Popen[Any]:
        """Start ``argv`` inside namespace ``side`` ('a' or 'b') in its own process group; ended on close()."""
        proc = subprocess.Popen(["ip", "netns", "exec", self.ns(side), *argv], start_new_session=True, **kwargs)
        self.procs.append(proc)
        return proc

    def run(self, side: str, argv: list[str], timeout: float = 60.0, **kwargs: Any) -> subprocess.CompletedProcess[Any]:
        """Run ``argv`` inside namespace ``side`` to completion."""
        return subprocess.run(["ip", "netns", "exec", self.ns(side), *argv], timeout=timeout, **kwargs)

    def link_down(self) -> None:
        """Pull the cable: A's end goes down, so neither side reaches the other."""
        _ip("-n", self.ns_a, "link", "set", self.veth_a, "down")

    def link_up(self) -> None:
        """Plug the cable back in."""
        _ip("-n", self.ns_a, "link", "set", self.veth_a, "up")

    @staticmethod
    def stop(proc: subprocess.Popen[Any], grace_s: float = 5.0) -> int | None:
        """SIGINT (as Ctrl-C), then SIGTERM, then SIGKILL, to the process's group; its exit code."""
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if proc.poll() is not None:
                break
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        return proc.poll()

    def close(self) -> None:
        """End every process started here and delete both namespaces (and with them the cable)."""
        for proc in self.procs:
            self.stop(proc, grace_s=3.0)
        self.procs.clear()
        for ns in self._made:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        self._made.clear()


RIG_WORLD = """name = "netns-open"
size_um = [2000, 2000]
start_um = [500, 1000]
targets_um = {targets}
"""

RIG_PROFILE = """# A two-host rig for tests and benchmarks: host microscope in namespace A, host planner in namespace B,
# linked by mutual TLS over a veth cable. Made by tests/support/netns.py (TwoHostRig).
description = "two hosts in network namespaces (test rig)"
rig = "{rig}"
seed = 3

[clock]
mode = "wall"

[world]
file = "world.toml"

[zenoh.transport.link.tls]
root_ca_certificate = "certs/ca.pem"
enable_mtls = true

[hosts.microscope]
preflight = true
preflight_wait_s = 40
[hosts.microscope.zenoh]
listen.endpoints = ["tcp/127.0.0.1:7447", "tls/{addr_a}:7448"]
[hosts.microscope.zenoh.transport.link.tls]
listen_certificate = "certs/microscope.pem"
listen_private_key = "certs/microscope.key"
connect_certificate = "certs/microscope.pem"
connect_private_key = "certs/microscope.key"

[hosts.planner]
record = {record_b}
preflight = true
preflight_wait_s = 40
[hosts.planner.zenoh]
listen.endpoints = ["tcp/127.0.0.1:7447"]
connect.endpoints = ["tls/{addr_a}:7448"]
[hosts.planner.zenoh.transport.link.tls]
listen_certificate = "certs/planner.pem"
listen_private_key = "certs/planner.key"
connect_certificate = "certs/planner.pem"
connect_private_key = "certs/planner.key"

[nodes.sim]
plugin = "simulator"
host = "microscope"
rate_hz = {rate_hz}
[nodes.sim.params]
camera_fps = {rate_hz}
um_per_px = 8.0
n_targets = {n_targets}
target_speed_um_s = 0.0
v_max_um_s = 120.0
noise_um_sqrt_s = 1.0
watchdog_s = {watchdog_s}
stop_when_done = false

[nodes.detector]
plugin = "blob"
host = "microscope"

[nodes.coil]
plugin = "coil"
host = "microscope"
rate_hz = 100.0
[nodes.coil.params]
watchdog_s = {watchdog_s}

[nodes.planner]
plugin = "orrt_star"
host = "planner"
nice = 10

[nodes.selector]
plugin = "shortest_path"
host = "planner"

[nodes.controller]
plugin = "sm"
host = "planner"
[nodes.controller.params]
k = 5.60328
c_i = 0.0219408
eps = 20.2925
boundary_um = 0.543155
c_v = 0.00321807
"""


class TwoHostRig:
    """A real two-host swarmbus rig in a :class:`NetnsPair`: certificates, profile, both hosts and a watcher.

    Simulator, blob detector and coil driver run on host ``microscope`` (namespace A); planner, selector
    and SM controller on host ``planner`` (namespace B), linked by mutual TLS. The watcher (inside A)
    collects every ``truth``, ``coil`` and ``command`` message with its receipt time in :attr:`events`.
    """

    def __init__(self, workdir: Path, watchdog_s: float = 0.3, rate_hz: float = 20.0, rig: str = "nsrig",
                 record_b: bool = False, targets_um: tuple[tuple[float, float], ...] = ((850, 1000), (850, 1450))
                 ) -> None:
        from swarmbus.config.registry import registry

        self.dir = Path(workdir)
        self.rig = rig
        self.watchdog_s = watchdog_s
        self.pair = NetnsPair()
        self.events: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        self.hosts: dict[str, subprocess.Popen[Any]] = {}
        self.watcher: subprocess.Popen[Any] | None = None
        try:
            missing = {"orrt_star", "shortest_path", "sm", "blob", "coil", "simulator"} - set(registry().plugins)
            if missing:
                raise RuntimeError(f"the two-host rig needs the plugins {', '.join(sorted(missing))}")
            self.dir.mkdir(parents=True, exist_ok=True)
            self._make_certs()
            (self.dir / "world.toml").write_text(RIG_WORLD.format(targets=json.dumps([list(t) for t in targets_um])))
            self.profile = self.dir / "rig.toml"
            self.profile.write_text(RIG_PROFILE.format(rig=rig, addr_a=self.pair.addr_a, rate_hz=rate_hz,
                                                       watchdog_s=watchdog_s, record_b=str(record_b).lower(),
                                                       n_targets=len(targets_um)))
        except Exception:
            self.pair.close()
            raise

    def _make_certs(self) -> None:
        from swarmbus.rig.certs import make_ca, make_host_cert

        certs = self.dir / "certs"
        ca = make_ca(certs)
        make_host_cert(certs, ca, "microscope", [self.pair.addr_a])
        make_host_cert(certs, ca, "planner", [self.pair.addr_b])

    @staticmethod
    def swarmbus(*args: str) -> list[str]:
        """The command line of the ``swarmbus`` CLI of this interpreter's environment."""
        return [str(Path(sys.executable).with_name("swarmbus")), *args]

    def start(self, duration_s: float = 300.0) -> None:
        """Start both hosts (planner first; each waits in its pre-flight for the other)."""
        env = {**os.environ, "COLUMNS": "250"}
        for host, side in (("planner", "b"), ("microscope", "a")):
            log = open(self.dir / f"{host}.log", "wb")  # noqa: SIM115 - the process owns it until it ends
            argv = [*self.swarmbus(), "up", str(self.profile), "--host", host, "--duration", str(duration_s)]
            if host == "microscope":
                argv += ["--record", str(self.dir / "microscope.mcap")]
            self.hosts[host] = self.pair.popen(side, argv, stdout=log, stderr=subprocess.STDOUT, cwd=self.dir,
                                               env=env)

    def log(self, host: str) -> str:
        return (self.dir / f"{host}.log").read_text(errors="replace")

    def wait_log(self, host: str, text: str, timeout_s: float) -> bool:
        """Wait until ``text`` appears in a host's output."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log(host):
                return True
            if self.hosts[host].poll() is not None:
                return text in self.log(host)
            time.sleep(0.1)
        return False

    def start_watcher(self, timeout_s: float = 30.0) -> None:
        """Follow truth, coil and command inside namespace A once its hub is up."""
        deadline = time.monotonic() + timeout_s
        while self.watcher is None:
            proc = self.pair.popen("a", [sys.executable, __file__, "watch", self.rig, "truth", "coil",
                                         "command"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL)
            assert proc.stdout is not None
            first = proc.stdout.readline()
            if first:
                self.watcher = proc
                threading.Thread(target=self._read, args=(proc,), daemon=True).start()
                return
            proc.wait()
            if time.monotonic() > deadline:
                raise RuntimeError("the watcher could not reach host microscope's hub")
            time.sleep(0.5)

    def _read(self, proc: subprocess.Popen[Any]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            try:
                event = json.loads(line)
            except ValueError:
                continue
            with self._cond:
                self.events.append(event)
                self._cond.notify_all()

    def wait_event(self, predicate: Any, timeout_s: float, after_ns: int = 0) -> dict[str, Any] | None:
        """The first event received after ``after_ns`` for which ``predicate(event)`` holds, waiting for it."""
        deadline = time.monotonic() + timeout_s
        i = 0
        with self._cond:
            while True:
                for event in self.events[i:]:
                    if event["t"] >= after_ns and predicate(event):
                        return event
                i = len(self.events)
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(min(left, 0.2))

    def tracked(self, after_ns: int = 0) -> set[int]:
        """Ids of the targets the latest truth message reports tracked."""
        with self._cond:
            truths = [e for e in self.events if e["topic"] == "truth" and e["t"] >= after_ns]
        return {t["id"] for t in truths[-1]["msg"]["targets"] if not t["active"]} if truths else set()

    def stop(self) -> dict[str, int | None]:
        """Stop both hosts as Ctrl-C does and the watcher; their exit codes."""
        codes = {}
        if self.watcher is not None:
            self.pair.stop(self.watcher, grace_s=1.0)
        for host in ("microscope", "planner"):
            if host in self.hosts:
                codes[host] = self.pair.stop(self.hosts[host], grace_s=8.0)
        return codes

    def close(self) -> None:
        """Stop everything and delete the namespaces."""
        try:
            self.stop()
        finally:
            self.pair.close()


def watch(rig: str, topics: list[str], endpoint: str = "tcp/127.0.0.1:7447") -> None:
    """Print every message of ``topics`` as a JSON line until stdin closes or the process is ended."""
    from swarmbus.config.zenoh import node_settings
    from swarmbus.runtime.bus import data_key, open_session

    def on_sample(sample: Any) -> None:
        line = json.dumps({"t": time.time_ns(), "topic": str(sample.key_expr).rsplit("/", 1)[-1],
                           "msg": json.loads(sample.payload.to_bytes())})
        sys.stdout.write(line + "\n")
        sys.stdout.flush()

    with open_session(node_settings(endpoint), where="netns watch") as session:
        subs = [session.declare_subscriber(data_key(rig, t), on_sample) for t in topics]
        sys.stdout.write(json.dumps({"t": time.time_ns(), "topic": "@ready"}) + "\n")
        sys.stdout.flush()
        with contextlib.suppress(KeyboardInterrupt):
            sys.stdin.read()
        for sub in subs:
            sub.undeclare()


def main(argv: list[str]) -> int:
    if len(argv) >= 2 and argv[0] == "watch":
        watch(argv[1], argv[2:])
        return 0
    sys.stderr.write(f"usage: python tests/support/netns.py watch RIG TOPIC...\n({Path(__file__).name})\n")
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
