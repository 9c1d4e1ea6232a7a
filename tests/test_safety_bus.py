"""The coil fails safe on every path, over a real bus: one rig (coil driver, dry-run backend, recorder) runs
under ``swarmbus up`` and a separate Zenoh session plays controller and intruder. Each test is a row of the
table in docs/safety.md; the last ones feed the rig messages that Hypothesis generates."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import textwrap
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh
from conftest import SWARMBUS, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarmbus.contract.messages import Command, Swarm, encode
from swarmbus.record.mcap_file import read_recording
from swarmbus.runtime.bus import free_port, make_config

RIG = "safe"
WATCHDOG_S = 0.3
RATE_HZ = 100.0
MAX_A = 3.0  # 10 mT at 2 mT/A needs 5 A: the current limit acts on every enabled tick
#: The promise of docs/safety.md: off within watchdog_s + one tick + this scheduling slice of a loaded machine.
SCHEDULING_SLICE_S = 0.25
LOST_TIMEOUT_S = 0.5

PROFILE = f"""
rig = "{RIG}"
seed = 1
[clock]
mode = "wall"
[nodes.coil]
plugin = "coil"
rate_hz = {RATE_HZ}
[nodes.coil.params]
watchdog_s = {WATCHDOG_S}
lost_timeout_s = {LOST_TIMEOUT_S}
max_command_age_s = 0.5
max_current_A = [{MAX_A}, {MAX_A}, {MAX_A}]
dry_run_log = "{{log}}"
"""


@dataclass
class Rig:
    """A running coil rig and a session of our own on its hub."""

    proc: subprocess.Popen[str]
    dir: Path
    port: int
    session: Any
    coil: list[tuple[int, dict[str, Any]]] = field(default_factory=list)  # (receipt wall ns, coil message)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def put(self, topic: str, payload: bytes, sender: str = "tester:1") -> None:
        self.session.put(f"swarmbus/{RIG}/{topic}", payload, attachment=sender.encode())

    def command(self, stamp_ns: int | None = None, **kw: Any) -> None:
        msg = Command(stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns,
                      alpha_d_rad=kw.pop("alpha_d_rad", 0.4), gamma_v_rad=kw.pop("gamma_v_rad", 0.2), **kw)
        self.put("command", encode(msg))

    def steer(self, seconds: float, **kw: Any) -> None:
        """Good commands at 50 Hz for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.command(**kw)
            time.sleep(0.02)

    def since(self, t_ns: int) -> list[dict[str, Any]]:
        with self.lock:
            return [m for t, m in self.coil if t >= t_ns]

    def wait_off(self, after_ns: int, timeout_s: float = 5.0) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            off = [m for m in self.since(after_ns) if not m["enabled"]]
            if off:
                return off[0]
            time.sleep(0.01)
        raise AssertionError("the field never went off")

    def csv_currents(self) -> list[tuple[float, float, float]]:
        rows = (self.dir / "coil.csv").read_text().splitlines()
        return [tuple(float(v) for v in r.split(",")) for r in rows if r]  # type: ignore[misc]


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    d = tmp_path_factory.mktemp("saferig")
    (d / "rig.toml").write_text(textwrap.dedent(PROFILE.format(log=d / "coil.csv")))
    port = free_port()
    proc = subprocess.Popen([SWARMBUS, "up", str(d / "rig.toml"), "--duration", "300", "--record", str(d / "run.mcap"),
                             "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    conf = make_config({"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
                        "scouting": {"multicast": {"enabled": False}}})
    deadline = time.monotonic() + 60
    session = None
    while session is None:
        try:
            session = zenoh.open(conf)
        except Exception:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise
            time.sleep(0.2)
    r = Rig(proc, d, port, session)

    def on_coil(sample: Any) -> None:
        with r.lock:
            r.coil.append((time.time_ns(), json.loads(sample.payload.to_bytes())))

    sub = session.declare_subscriber(f"swarmbus/{RIG}/coil", on_coil)
    while not r.since(0):
        assert time.monotonic() < deadline and proc.poll() is None, "the coil never published"
        time.sleep(0.05)
    yield r
    sub.undeclare()
    session.close()
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=30)


def test_no_command_yet_means_no_field(rig: Rig) -> None:
    first = rig.since(0)[:5]
    assert first and all(not m["enabled"] and m["currents_A"] == [0.0, 0.0, 0.0] for m in first)
    assert first[0]["reason"] == "no command yet"


def test_a_field_too_large_is_held_at_the_current_limit(rig: Rig) -> None:
    t0 = time.time_ns()
    rig.steer(0.6)
    on = [m for m in rig.since(t0) if m["enabled"]]
    assert len(on) > 20
    assert max(abs(i) for m in on for i in m["currents_A"]) == pytest.approx(MAX_A, rel=1e-6)
    assert all("current limit" in m["reason"] for m in on[5:])


def test_silence_turns_the_field_off_within_the_watchdog_bound(rig: Rig) -> None:
    rig.steer(0.4)
    last = time.time_ns()
    off = rig.wait_off(last)
    # The promise (docs/safety.md): watchdog_s + one tick + one scheduling slice; the tight figure is in
    # tools/bench_watchdog.py.
    assert (off["wall_ns"] - last) * 1e-9 <= WATCHDOG_S + 1 / RATE_HZ + SCHEDULING_SLICE_S
    assert off["reason"].startswith("watchdog") and off["currents_A"] == [0.0, 0.0, 0.0]


def test_a_command_that_disables_the_field_turns_it_off_at_the_next_tick(rig: Rig) -> None:
    rig.steer(0.3)
    t0 = time.time_ns()
    rig.steer(0.3, enabled=False)
    off = rig.wait_off(t0)
    assert off["reason"] == "command disabled the field"
    assert not any(m["enabled"] for m in rig.since(t0 + int(0.1e9)))


@pytest.mark.parametrize("skew_s", [-2.0, 2.0], ids=["stale", "future"])
def test_stale_or_future_stamps_are_ignored_so_the_watchdog_acts(rig: Rig, skew_s: float) -> None:
    rig.steer(0.3)
    t0 = time.time_ns()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        rig.command(stamp_ns=time.time_ns() + int(skew_s * 1e9))
        time.sleep(0.02)
    off = rig.wait_off(t0)
    assert off["reason"].startswith("watchdog")
    assert not any(m["enabled"] for m in rig.since(t0 + int((WATCHDOG_S + 0.3) * 1e9)))


def test_a_lost_swarm_turns_the_field_off(rig: Rig) -> None:
    rig.steer(0.3)
    t0 = time.time_ns()
    end = time.monotonic() + 1.2
    while time.monotonic() < end:
        rig.command()
        rig.put("swarm", encode(Swarm(stamp_ns=time.time_ns(), lost=True)))
        time.sleep(0.02)
    off = rig.wait_off(t0)
    assert off["reason"].startswith("swarm lost")
    rig.put("swarm", encode(Swarm(stamp_ns=time.time_ns(), lost=False)))


BROKEN_COMMANDS = [
    b"not json at all",
    b"",
    b"\xff\xfe\x00garbage",
    b'{"stamp_ns": 1, "alpha_d_rad": null, "gamma_v_rad": 0.1}',
    b'{"stamp_ns": 1, "alpha_d_rad": NaN, "gamma_v_rad": 0.1}',
    b'{"stamp_ns": 1, "alpha_d_rad": 1e999, "gamma_v_rad": 0.1}',
    b'{"stamp_ns": 1, "alpha_d_rad": -Infinity, "gamma_v_rad": 0.1}',
    b'{"stamp_ns": "soon", "alpha_d_rad": 0.1, "gamma_v_rad": 0.1}',
    b'{"x_um": 1.0, "lost": false}',  # a swarm message on the command topic: wrong schema
    b'[1, 2, 3]',
    b'{"stamp_ns": 1, "alpha_d_rad": 0.1, "gamma_v_rad": 0.1, "enabled": "yes"}',
    b"{" * 10000,
]


def test_broken_commands_are_dropped_counted_and_leave_the_field_to_the_watchdog(rig: Rig) -> None:
    rig.steer(0.3)
    t_bad = time.time_ns()
    for i, payload in enumerate(BROKEN_COMMANDS * 3):
        rig.put("command", payload, sender=f"intruder:{i + 1}")
    off = rig.wait_off(t_bad)
    assert off["reason"].startswith("watchdog")  # the broken ones did not refresh it, nor did they crash it
    t_good = time.time_ns()
    rig.steer(0.3)
    assert any(m["enabled"] for m in rig.since(t_good)), "the coil went on after the broken messages"
    status = run_cli("status", "--connect", f"tcp/127.0.0.1:{rig.port}", "--rig", RIG, "--window", "0.5")
    text = " ".join(status.stdout.split())
    assert "dropped that failed to decode" in text, status.stdout + status.stderr
    assert "coil:" in text and "dropped on 'command' from intruder" in text
    log = (rig.dir / "run.logs" / "coil.log").read_text()
    assert "from intruder:" in log and "Traceback" not in log
    # At most one drop line a second: the 36 drops came in a burst.
    assert log.count("failed to decode") <= 3


def test_a_nan_angle_inside_the_driver_switches_off_at_once() -> None:
    """The in-process path (a plugin handing a NaN angle to the driver, no bus between): off, not slewed."""
    from swarmbus_plugins.coil.driver import CoilDriver

    from swarmbus.contract.testing import make_plugin

    coil, node = make_plugin(CoilDriver, {"max_current_A": [MAX_A] * 3, "max_slew_A_s": [10.0] * 3})
    for k in range(50):
        node.time_ns = k * 10_000_000
        coil.on_message("command", Command(stamp_ns=node.time_ns, alpha_d_rad=0.3, gamma_v_rad=0.1))
        coil.on_tick(node.time_ns)
    assert abs(coil.currents).max() > 0
    coil.on_message("command", Command(stamp_ns=node.time_ns, alpha_d_rad=math.nan, gamma_v_rad=0.1))
    node.time_ns += 10_000_000
    coil.on_tick(node.time_ns)
    assert coil.currents.tolist() == [0.0, 0.0, 0.0]
    assert coil.backend.records[-1] == (0.0, 0.0, 0.0)


# --- Hypothesis: generated messages, valid and broken, into the running coil --------------------------------
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anything = st.recursive(st.none() | st.booleans() | st.integers() | finite | st.text(max_size=8),
                        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner,
                                                                                     max_size=3), max_leaves=8)
NUMBER_TEXT = st.sampled_from(["NaN", "Infinity", "-Infinity", "1e999", "-1e400", "null", "\"1\"", "1e-400", "0"])


@st.composite
def command_payloads(draw: st.DrawFn) -> bytes:
    """A command as JSON bytes: valid (any finite angles, any stamp), with a broken field, or not JSON."""
    kind = draw(st.sampled_from(["valid", "field", "number", "bytes", "shape"]))
    base = {"stamp_ns": time.time_ns() + draw(st.integers(-3_000_000_000, 3_000_000_000)),
            "alpha_d_rad": draw(finite), "gamma_v_rad": draw(finite), "enabled": draw(st.booleans())}
    if kind == "valid":
        return json.dumps(base).encode()
    if kind == "field":
        base[draw(st.sampled_from(sorted(base)))] = draw(anything)
        return json.dumps(base).encode()
    if kind == "number":
        text = json.dumps(base)
        key = draw(st.sampled_from(["alpha_d_rad", "gamma_v_rad", "stamp_ns"]))
        value = json.dumps(base[key])
        return text.replace(f'"{key}": {value}', f'"{key}": {draw(NUMBER_TEXT)}').encode()
    if kind == "bytes":
        return draw(st.binary(max_size=64))
    return json.dumps(draw(anything)).encode()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(payloads=st.lists(st.tuples(st.sampled_from(["command", "swarm"]), command_payloads()), min_size=1,
                         max_size=6))
def test_generated_messages_never_crash_the_coil_nor_exceed_its_limit(rig: Rig, payloads: list[tuple[str, bytes]]
                                                                      ) -> None:
    for topic, payload in payloads:
        rig.put(topic, payload, sender="fuzz:1")
    time.sleep(0.01)
    assert rig.proc.poll() is None


def test_after_the_generated_messages_the_coil_is_alive_and_was_never_above_its_limit(rig: Rig) -> None:
    t0 = time.time_ns()
    rig.steer(0.3)
    assert any(m["enabled"] for m in rig.since(t0)), "the coil still acts on good commands"
    currents = rig.csv_currents()
    assert len(currents) > 100
    assert max(abs(i) for row in currents for i in row) <= MAX_A * (1 + 1e-6)
    with rig.lock:
        assert all(max(abs(i) for i in m["currents_A"]) <= MAX_A * (1 + 1e-6) for _, m in rig.coil)
    assert "Traceback" not in (rig.dir / "run.logs" / "coil.log").read_text()


def test_the_run_ends_cleanly_and_its_outcome_and_recording_name_the_drops(rig: Rig) -> None:
    rig.proc.send_signal(signal.SIGINT)
    _, err = rig.proc.communicate(timeout=30)
    err = " ".join(err.split())
    assert rig.proc.returncode == 130, err  # interrupted, not failed: no node crashed
    assert "message(s) that failed to decode" in err and "coil:" in err and "from intruder" in err
    assert rig.csv_currents()[-1] == (0.0, 0.0, 0.0)  # the driver zeroed the coil on the way out
    rec = read_recording(rig.dir / "run.mcap")
    assert not rec.truncated and not rec.invalid
    dropped = rec.topic("dropped")
    assert {m.data["sender"].split(":")[0] for m in dropped} >= {"intruder", "fuzz"}
    assert all(m.data["topic"] in ("command", "swarm") and m.data["error"] for m in dropped)
    report = run_cli("report", str(rig.dir / "run.mcap"), "--no-figures")
    assert report.returncode == 0 and "Traceback" not in report.stderr, report.stderr
    logs = run_cli("logs", str(rig.dir / "run.mcap"), "--node", "coil")
    assert logs.returncode == 0 and "from intruder:" in logs.stdout


def test_nan_or_infinite_limits_are_refused_at_start() -> None:
    from swarmbus_plugins.coil.driver import CoilDriver

    from swarmbus.contract.errors import SwarmbusError
    from swarmbus.contract.testing import make_plugin

    for params in ({"max_current_A": [math.nan] * 3}, {"max_slew_A_s": [math.inf, 1.0, 1.0]},
                   {"field_mT": math.nan}, {"watchdog_s": math.inf}):
        with pytest.raises(SwarmbusError):
            make_plugin(CoilDriver, params)


def test_limit_currents_never_passes_a_nan() -> None:
    import numpy as np
    from swarmbus_plugins.coil.field import limit_currents

    for target, prev in (([math.nan, 1.0, 1.0], [0.0] * 3), ([1.0] * 3, [math.nan, 0.0, 0.0])):
        out, why = limit_currents(np.array(target), np.array(prev), 0.01, [3.0] * 3, [100.0] * 3)
        assert out.tolist() == [0.0, 0.0, 0.0] and why == ["non-finite: off"]
    out, _ = limit_currents(np.array([5.0, 0, 0]), np.zeros(3), 0.01, [math.nan] * 3, [100.0] * 3)
    assert out.tolist() == [0.0, 0.0, 0.0]
