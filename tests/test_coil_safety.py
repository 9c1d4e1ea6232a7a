"""Coil safety: the field goes to zero on stop, watchdog, disabled command, lost swarm and a host crash."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from swarmbus_plugins.coil.driver import CoilDriver
from swarmbus_plugins.coil.safety import Safety

from swarmbus.contract.messages import Command, Swarm
from swarmbus.contract.testing import make_plugin

S = 1_000_000_000


def test_safety_watchdog_is_a_pure_function_of_time() -> None:
    s = Safety(watchdog_s=0.5, lost_timeout_s=1.0)
    assert s.check(0) == (False, "no command yet")
    s.on_command(1 * S, enabled=True)
    assert s.check(1 * S + S // 2) == (True, "")
    ok, reason = s.check(1 * S + S // 2 + 1)
    assert not ok and reason.startswith("watchdog")
    s.on_command(2 * S, enabled=False)
    assert s.check(2 * S) == (False, "command disabled the field")


def test_safety_lost_timeout_counts_from_the_first_lost_report() -> None:
    s = Safety(watchdog_s=10.0, lost_timeout_s=1.0)
    s.on_command(0, True)
    s.on_swarm(0, lost=True)
    s.on_swarm(S // 2, lost=True)  # a later lost report does not restart the count
    assert s.check(S)[0]
    ok, reason = s.check(S + 1)
    assert not ok and reason.startswith("swarm lost")
    s.on_swarm(S + 2, lost=False)
    assert s.check(S + 3)[0]
    s.stop()
    assert s.check(S + 4) == (False, "stopped")


def _run(plugin, node, t_ns: int, command: Command | None = None, swarm: Swarm | None = None):
    node.time_ns = t_ns
    if command is not None:
        plugin.on_message("command", command)
    if swarm is not None:
        plugin.on_message("swarm", swarm)
    plugin.on_tick(t_ns)
    return node.last("coil")


def _cmd(t_ns: int, enabled: bool = True) -> Command:
    return Command(stamp_ns=t_ns, alpha_d_rad=0.4, gamma_v_rad=0.3, enabled=enabled)


def test_driver_field_on_with_command_and_off_after_watchdog() -> None:
    plugin, node = make_plugin(CoilDriver, {"watchdog_s": 0.2})
    assert not _run(plugin, node, 0).enabled  # no command yet
    for k in range(1, 20):  # commands every 10 ms
        coil = _run(plugin, node, k * S // 100, _cmd(k * S // 100))
    assert coil.enabled and abs(np.linalg.norm(coil.field_mT) - 10.0) < 1e-6
    assert np.linalg.norm(plugin.backend.records[-1]) > 1.0
    t_last = 19 * S // 100
    coil = _run(plugin, node, t_last + S // 5)  # exactly at the watchdog limit: still on
    assert coil.enabled
    coil = _run(plugin, node, t_last + S // 5 + S // 100)
    assert not coil.enabled and coil.reason.startswith("watchdog")
    assert coil.field_mT == (0.0, 0.0, 0.0) and plugin.backend.records[-1] == (0.0, 0.0, 0.0)


def test_driver_ignores_a_command_that_arrives_too_late() -> None:
    plugin, node = make_plugin(CoilDriver, {"watchdog_s": 0.5, "max_command_age_s": 0.3})
    assert _run(plugin, node, S, _cmd(S - S // 10)).enabled  # 0.1 s old: taken
    coil = _run(plugin, node, 2 * S, _cmd(2 * S - S // 2))  # 0.5 s old, e.g. buffered during an outage
    assert not coil.enabled and coil.reason.startswith("watchdog")


def test_driver_zeroes_on_disabled_command_and_lost_swarm() -> None:
    plugin, node = make_plugin(CoilDriver, {"lost_timeout_s": 0.3, "watchdog_s": 5.0})
    for k in range(1, 5):
        assert _run(plugin, node, k * S // 100, _cmd(k * S // 100)).enabled
    coil = _run(plugin, node, 5 * S // 100, _cmd(5 * S // 100, enabled=False))
    assert not coil.enabled and plugin.backend.records[-1] == (0.0, 0.0, 0.0)
    lost = Swarm(stamp_ns=0, lost=True)
    t0 = S
    assert _run(plugin, node, t0, _cmd(t0), lost).enabled  # lost only just now: still driving
    assert _run(plugin, node, t0 + 3 * S // 10, _cmd(t0 + 3 * S // 10), lost).enabled
    coil = _run(plugin, node, t0 + 4 * S // 10, _cmd(t0 + 4 * S // 10), lost)
    assert not coil.enabled and coil.reason.startswith("swarm lost")
    assert plugin.backend.records[-1] == (0.0, 0.0, 0.0)


def test_driver_respects_limits_and_ramps_up_under_the_slew_limit() -> None:
    params = {"max_current_A": [3.0, 3.0, 3.0], "max_slew_A_s": [100.0, 100.0, 100.0]}
    plugin, node = make_plugin(CoilDriver, params)
    prev = np.zeros(3)
    for k in range(1, 200):
        coil = _run(plugin, node, k * S // 100, _cmd(k * S // 100))
        cur = np.array(coil.currents_A)
        assert np.all(np.abs(cur) <= 3.0 + 1e-9)
        assert np.all(np.abs(cur - prev) <= 100.0 * 0.01 + 1e-9)
        np.testing.assert_allclose(coil.field_mT, cur * 2.0)  # the published field is what the currents make
        prev = cur
    assert "limit" in coil.reason


def test_close_zeroes_the_backend() -> None:
    plugin, node = make_plugin(CoilDriver)
    for k in range(1, 5):
        _run(plugin, node, k * S // 100, _cmd(k * S // 100))
    backend = plugin.backend
    assert np.linalg.norm(backend.records[-1]) > 0
    plugin.close()
    assert backend.records[-1] == (0.0, 0.0, 0.0) and backend.closed


CHILD = textwrap.dedent("""
    import sys, time
    from swarmbus.contract.messages import Command
    from swarmbus.contract.testing import make_plugin
    from swarmbus_plugins.coil.driver import CoilDriver
    plugin, node = make_plugin(CoilDriver, {"dry_run_log": sys.argv[1], "watchdog_s": 1e6})
    for k in range(1, 6):
        node.time_ns = k * 10_000_000
        plugin.on_message("command", Command(stamp_ns=node.time_ns, alpha_d_rad=0.5, gamma_v_rad=0.4))
        plugin.on_tick(node.time_ns)
    print("driving", flush=True)
    if sys.argv[2] == "raise":
        raise RuntimeError("the host crashed")
    time.sleep(30)
""")


def _child(tmp_path: Path, mode: str) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / f"currents-{mode}.csv"
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(log), mode], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "driving"
    return proc, log


def _currents(log: Path) -> list[tuple[float, ...]]:
    return [tuple(map(float, line.split(","))) for line in log.read_text().splitlines()]


@pytest.mark.slow
def test_crash_of_the_host_process_zeroes_the_coil(tmp_path: Path) -> None:
    proc, log = _child(tmp_path, "raise")
    proc.wait(timeout=30)
    assert proc.returncode == 1 and "RuntimeError: the host crashed" in proc.stderr.read()  # type: ignore[union-attr]
    rows = _currents(log)
    assert any(np.linalg.norm(r) > 1 for r in rows) and rows[-1] == (0.0, 0.0, 0.0)


@pytest.mark.slow
def test_sigterm_zeroes_the_coil_and_still_ends_the_process(tmp_path: Path) -> None:
    proc, log = _child(tmp_path, "sleep")
    assert np.linalg.norm(_currents(log)[-1]) > 1
    os.kill(proc.pid, signal.SIGTERM)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGTERM  # the default SIGTERM action still ran after zeroing
    assert _currents(log)[-1] == (0.0, 0.0, 0.0)
