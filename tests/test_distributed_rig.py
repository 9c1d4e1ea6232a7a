"""A real two-host rig in network namespaces over mutual TLS: the loop closes across the cable, a cut cable
turns the field off within the watchdog time, and plugging it back resumes tracking without a restart.

Host microscope (namespace A) runs simulator, blob detector and coil driver; host planner (namespace B) runs
ORRT*, shortest-path selection and the SM controller. Needs root (CI runs as root); skipped elsewhere.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any

import pytest
from support.netns import TwoHostRig, unavailable

from swarmbus.analysis.latency import latency_chain, percentiles_ms

WATCHDOG_S = 0.3
COIL_RATE_HZ = 100.0
#: docs/safety.md: the margin a loaded machine may add to the watchdog (one scheduling slice).
SCHEDULING_SLICE_S = 0.25
REASON = unavailable()
pytestmark = [pytest.mark.slow, pytest.mark.skipif(bool(REASON), reason=f"two-host rig test skipped: {REASON}")]


def _coil(enabled: bool) -> Any:
    return lambda e: e["topic"] == "coil" and e["msg"]["enabled"] is enabled


def _tracked(n: int) -> Any:
    return lambda e: e["topic"] == "truth" and sum(not t["active"] for t in e["msg"]["targets"]) >= n


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Run the whole scenario once; each test asserts one part of what was observed."""
    seen: dict[str, Any] = {}
    rig = TwoHostRig(tmp_path_factory.mktemp("rig"), watchdog_s=WATCHDOG_S)
    seen["rig"] = rig
    try:
        rig.start()
        seen["preflight"] = rig.wait_log("microscope", "pre-flight passed", 45)
        if not seen["preflight"]:
            return seen
        rig.start_watcher()
        seen["first"] = rig.wait_event(_tracked(1), 40)
        if seen["first"] is None:
            return seen
        # Pull the cable while the swarm is driven towards the second target.
        rig.wait_event(_coil(True), 5, after_ns=time.time_ns())
        t_cut = time.time_ns()
        rig.pair.link_down()
        seen["t_cut"] = t_cut
        seen["last_command"] = max((e["t"] for e in rig.events if e["topic"] == "command" and e["t"] <= t_cut),
                                   default=None)
        seen["off"] = rig.wait_event(lambda e: e["topic"] == "coil" and "watchdog" in e["msg"]["reason"], 3,
                                     after_ns=t_cut)
        seen["lost_log"] = rig.wait_log("microscope", "host 'planner' lost", 5)
        time.sleep(max(0.0, 4.5 - (time.time_ns() - t_cut) * 1e-9))  # past the link lease: sessions must reconnect
        seen["during"] = [e for e in rig.events if e["topic"] == "coil" and e["t"] > t_cut + 0.5e9]
        t_up = time.time_ns()
        rig.pair.link_up()
        seen["t_up"] = t_up
        seen["on_again"] = rig.wait_event(_coil(True), 20, after_ns=t_up)
        seen["back_log"] = rig.wait_log("microscope", "host 'planner' is back", 10)
        env = {**os.environ, "COLUMNS": "250"}
        status = rig.pair.popen("a", rig.swarmbus("status", str(rig.profile), "--host", "microscope", "--window", "1"),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=rig.dir, env=env)
        doctor = rig.pair.popen("b", rig.swarmbus("doctor", str(rig.profile), "--host", "planner", "--wait", "3"),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=rig.dir, env=env)
        seen["second"] = rig.wait_event(_tracked(2), 40, after_ns=t_up)
        seen["status"] = (status.wait(30), status.stdout.read())  # type: ignore[union-attr]
        seen["doctor"] = (doctor.wait(30), doctor.stdout.read())  # type: ignore[union-attr]
    finally:
        seen["codes"] = rig.stop()
        rig.close()
    return seen


def test_hosts_pass_preflight_over_mutual_tls(run: dict[str, Any]) -> None:
    assert run["preflight"], run["rig"].log("microscope")[-2000:]
    assert "pre-flight passed" in run["rig"].log("planner")


def test_loop_closes_across_hosts_and_a_target_is_tracked(run: dict[str, Any]) -> None:
    assert run.get("first") is not None, "no target tracked:\n" + run["rig"].log("microscope")[-3000:]


def test_status_lists_nodes_of_both_hosts(run: dict[str, Any]) -> None:
    code, out = run["status"]
    assert code == 0, out
    for node in ("sim", "detector", "coil", "planner", "selector", "controller"):
        assert node in out
    assert "microscope" in out and "planner" in out and "MISSING" not in out


def test_doctor_passes_on_a_running_rig(run: dict[str, Any]) -> None:
    code, out = run["doctor"]
    assert code == 0, out
    assert "TLS handshake verified" in out and "round trip" in out and "clock microscope" in out


def test_cut_link_turns_field_off_within_watchdog(run: dict[str, Any]) -> None:
    off = run.get("off")
    assert off is not None, "the field stayed on after the link was cut"
    delay_s = (off["msg"]["wall_ns"] - run["t_cut"]) * 1e-9
    # The bound docs/safety.md promises: watchdog_s + one coil tick + one scheduling slice of a loaded
    # machine (the tight figure is measured by tools/bench_watchdog.py, not asserted here).
    bound_s = WATCHDOG_S + 1 / COIL_RATE_HZ + SCHEDULING_SLICE_S
    assert delay_s < bound_s, delay_s
    if run["last_command"] is not None:
        assert (off["msg"]["wall_ns"] - run["last_command"]) * 1e-9 < bound_s
    assert run["during"] and not any(e["msg"]["enabled"] for e in run["during"]), "field on while the link was down"


def test_host_says_when_the_other_host_is_lost_and_back(run: dict[str, Any]) -> None:
    assert run.get("lost_log"), run["rig"].log("microscope")[-2000:]
    assert run.get("back_log"), run["rig"].log("microscope")[-2000:]


def test_restored_link_resumes_tracking_without_restart(run: dict[str, Any]) -> None:
    assert run.get("on_again") is not None, "the field never came back on after the link returned"
    assert run.get("second") is not None, "the second target was not tracked after the link returned"
    log = run["rig"].log("microscope") + run["rig"].log("planner")
    assert "restarting '" not in log and "crashed with exit code" not in log
    tails = {h: run["rig"].log(h)[-1500:] for h in ("microscope", "planner")}
    assert run["codes"] == {"microscope": 130, "planner": 130}, tails  # both ran until told to stop


def test_recording_holds_the_latency_chain_across_hosts(run: dict[str, Any]) -> None:
    lat = latency_chain(run["rig"].dir / "microscope.mcap")
    assert lat, "no command could be traced back to a frame"
    assert all(c.chain[0].startswith("sim/") and c.chain[-1].startswith("controller/") for c in lat)
    stats = percentiles_ms(lat)
    assert 0 < stats["p50_ms"] < 1000, stats
    print(f"camera-to-command latency across namespaces: {stats}", file=sys.stderr)
