"""swarmbus up over real processes and a real Zenoh bus: recording, determinism, stop, crashes, bad input."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import textwrap
import time
from pathlib import Path

import pytest
from support.cli import alive, children_of, start_swarmbus, swarmbus

from swarmbus.record.mcap_file import read_recording, recover

PIPELINE = """
rig = "up"
seed = {seed}
[clock]
mode = "sim"
[world]
name = "open"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 2
stop_when_done = false
[nodes.detector]
plugin = "truth"
[nodes.path]
plugin = "fixed_path"
[nodes.path.params]
shape = "circle"
radius_um = 400.0
[nodes.controller]
plugin = "sm"
"""

WALKERS = """
rig = "w"
seed = 2
[clock]
mode = "{mode}"
[policy]
on_crash = "{policy}"
max_restarts = 1
backoff_s = 0.2
[nodes.walk]
plugin = "walker"
[nodes.walk.params]
{walk_params}
[nodes.home]
plugin = "homing"
"""


def profile(tmp_path: Path, text: str, name: str = "p.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def survivors_report(pids: set[int], log_dir: Path) -> str:
    """Where surviving nodes are stuck (their thread dumps, via faulthandler on SIGUSR1); then kill them."""
    for pid in pids:
        os.kill(pid, signal.SIGUSR1)
    time.sleep(0.5)
    lines = []
    for pid in pids:
        with contextlib.suppress(OSError):
            lines.append(f"pid {pid}: {Path(f'/proc/{pid}/stat').read_text()[:80]} wchan "
                         f"{Path(f'/proc/{pid}/wchan').read_text()}")
        os.kill(pid, signal.SIGKILL)
    for log in sorted(log_dir.glob("*.log")):
        lines.append(f"--- {log.name}\n{log.read_text(errors='replace')[-3000:]}")
    return "\n".join(lines)


def comparable(path: Path) -> list[tuple[str, str]]:
    """Every message with its topic, minus receipt times: what determinism promises."""
    return [(m.topic, json.dumps(m.data, sort_keys=True)) for m in read_recording(path).messages]


@pytest.mark.slow
def test_pipeline_records_every_topic_with_schemas_and_metadata(tmp_path, port):
    rec_path = tmp_path / "run.mcap"
    out = swarmbus("up", str(profile(tmp_path, PIPELINE.format(seed=4))), "--duration", "3", "--record", str(rec_path),
                  "--port", str(port), check=True)
    assert str(rec_path) in " ".join(out.stderr.split())
    rec = read_recording(rec_path)
    assert not rec.truncated
    counts = {t: len(rec.topic(t)) for t in rec.topics}
    assert counts["frame"] == counts["truth"] == counts["swarm"] == counts["command"] == 30
    assert counts["path"] >= 3
    assert rec.schemas["frame"] == "foxglove.CompressedImage" and rec.schemas["command"] == "swarmbus.Command"
    assert json.loads(rec.metadata["profile"]["resolved"])["nodes"]["sim"]["plugin"] == "simulator"
    assert rec.metadata["run"]["seed"] == "4" and rec.metadata["run"]["clock"] == "sim"
    assert "git" in rec.metadata["run"] and rec.metadata["plugins"]["sm"].startswith("swarmbus ")
    frame = rec.topic("frame")[5]
    assert frame.stamp_ns == 500_000_000 and frame.data["timestamp"] == {"sec": 0, "nsec": 500_000_000}
    command = rec.topic("command")[5].data
    assert command["stamp_ns"] == 500_000_000 and command["parents"]


@pytest.mark.slow
def test_same_seed_gives_the_same_messages(tmp_path, port):
    runs = []
    for i in range(2):
        path = tmp_path / f"r{i}.mcap"
        swarmbus("up", str(profile(tmp_path, PIPELINE.format(seed=9))), "--duration", "4", "--record", str(path),
                "--port", str(port), check=True)
        runs.append(comparable(path))
    assert sorted(runs[0]) == sorted(runs[1])
    other = tmp_path / "other.mcap"
    swarmbus("up", str(profile(tmp_path, PIPELINE.format(seed=10), "q.toml")), "--duration", "4", "--record",
            str(other), "--port", str(port), check=True)
    assert sorted(comparable(other)) != sorted(runs[0])


def start_up(tmp_path: Path, text: str, port: int, *extra: str) -> subprocess.Popen[str]:
    """``swarmbus up`` of ``text`` in the background, recording to run.mcap (conftest stops it after the test)."""
    return start_swarmbus("up", str(profile(tmp_path, text)), "--record", str(tmp_path / "run.mcap"), "--port",
                          str(port), *extra)


def wait_for_messages(path: Path, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.stat().st_size > 2000:
            return
        time.sleep(0.1)
    raise AssertionError("the run recorded nothing")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_everything_within_two_seconds_and_keeps_the_recording(walker_dist, tmp_path, port, sig):
    host = start_up(tmp_path, WALKERS.format(mode="wall", policy="stop", walk_params="step_um = 1.0"), port)
    wait_for_messages(tmp_path / "run.mcap")
    nodes = children_of(host.pid)
    assert len(nodes) == 3  # walker, homing, recorder
    t0 = time.monotonic()
    host.send_signal(sig)
    _, err = host.communicate(timeout=10)
    # The promise is 2 s (STOP_GRACE_S per group); 1.5 s of margin for a busy 2-core machine.
    assert time.monotonic() - t0 < 2.0 + 1.5
    assert host.returncode == 130  # interrupted (docs/cli.md), for Ctrl-C and SIGTERM alike
    assert "by force" not in err  # the orderly stop, not the interrupt guard's forced end
    time.sleep(0.1)
    assert not alive(nodes)
    rec = read_recording(tmp_path / "run.mcap")
    assert not rec.truncated and len(rec.topic("swarm")) >= 5


@pytest.mark.slow
def test_crash_with_stop_policy_reports_the_traceback_and_fails(walker_dist, tmp_path, port):
    host = start_up(tmp_path, WALKERS.format(mode="sim", policy="stop", walk_params="crash_after = 5"), port)
    _, err = host.communicate(timeout=60)
    assert host.returncode == 1
    assert "node 'walk' (plugin walker) crashed" in err and "ZeroDivisionError: walker crashed on purpose" in err
    assert "Traceback" in err  # the node's own traceback is the report
    rec = read_recording(tmp_path / "run.mcap")
    assert not rec.truncated and len(rec.topic("swarm")) == 4


@pytest.mark.slow
def test_crash_with_restart_policy_restarts_with_backoff(walker_dist, tmp_path, port):
    host = start_up(tmp_path, WALKERS.format(mode="wall", policy="restart", walk_params="crash_after = 3"), port)
    _, err = host.communicate(timeout=60)
    assert "restarting 'walk' in 0.2 s (restart 1 of 1)" in " ".join(err.split())
    assert err.count("crashed with exit code 1:") == 2  # the second crash exhausts max_restarts = 1
    assert host.returncode == 1


@pytest.mark.slow
def test_node_raising_at_start_is_one_paragraph_and_leaves_no_process(walker_dist, tmp_path, port):
    host = start_up(tmp_path, WALKERS.format(mode="sim", policy="stop", walk_params="fail_at_start = true"), port)
    seen: set[int] = set()
    while host.poll() is None:
        seen |= children_of(host.pid)
        time.sleep(0.02)
    err = " ".join(host.stderr.read().split())
    assert host.returncode == 1
    assert "node 'walk' (plugin walker) failed at start: RuntimeError: walker was told to fail at start" in err
    assert "Traceback" not in err and "walk.log" in err
    time.sleep(0.2)
    assert seen and not alive(seen)


@pytest.mark.slow
def test_a_hanging_node_is_named_after_its_wall_time_limit(walker_dist, tmp_path, port):
    text = WALKERS.format(mode="sim", policy="stop", walk_params="hang_at = 3").replace(
        'mode = "sim"', 'mode = "sim"\nnode_timeout_s = 1.0')
    host = start_up(tmp_path, text, port)
    _, err = host.communicate(timeout=60)
    err = " ".join(err.split())
    assert host.returncode == 1
    assert "node(s) walk did not answer the tick at t = 0.200 s within 1 s of wall time" in err
    assert not read_recording(tmp_path / "run.mcap").truncated


def test_port_in_use_is_named(walker_dist, tmp_path, port):
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen()
        out = swarmbus("up", str(profile(tmp_path, WALKERS.format(mode="sim", policy="stop", walk_params=""))),
                      "--duration", "1", "--port", str(port))
    message = " ".join(out.stderr.split())
    assert out.returncode == 2
    assert f"cannot listen on tcp/127.0.0.1:{port}" in message and "Address already in use" in message


@pytest.mark.slow
def test_host_killed_outright_takes_its_nodes_and_loses_at_most_a_chunk(walker_dist, tmp_path, port):
    host = start_up(tmp_path, WALKERS.format(mode="wall", policy="stop", walk_params="step_um = 1.0"), port)
    wait_for_messages(tmp_path / "run.mcap")
    time.sleep(2.0)
    nodes = children_of(host.pid)
    os.kill(host.pid, signal.SIGKILL)
    host.wait(timeout=10)
    deadline = time.monotonic() + 3
    while alive(nodes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(nodes), survivors_report(alive(nodes), tmp_path / "run.logs")
    fixed = tmp_path / "fixed.mcap"
    count, _ = recover(tmp_path / "run.mcap", fixed)
    rec = read_recording(fixed)
    assert not rec.truncated and count == len(rec.messages) and len(rec.topic("swarm")) >= 10
    assert "profile" in rec.metadata


def test_sim_clock_refuses_to_split_across_hosts(tmp_path, port):
    text = PIPELINE.format(seed=1) + '\n[hosts.a]\n[hosts.b]\n'
    text = text.replace('plugin = "simulator"', 'plugin = "simulator"\nhost = "a"').replace(
        'plugin = "sm"', 'plugin = "sm"\nhost = "b"')
    out = swarmbus("up", str(profile(tmp_path, text)), "--host", "a", "--duration", "1", "--port", str(port))
    assert out.returncode == 2
    assert "the sim clock steps every node from one host" in " ".join(out.stderr.split())


@pytest.mark.slow
def test_logs_show_a_crashed_nodes_traceback(walker_dist, tmp_path, port):
    host = start_up(tmp_path, WALKERS.format(mode="sim", policy="stop", walk_params="crash_after = 2"), port)
    host.communicate(timeout=60)
    out = swarmbus("logs", str(tmp_path / "run.mcap"), "--node", "walk", check=True)
    assert "ZeroDivisionError: walker crashed on purpose" in out.stdout and "home" not in out.stdout
    bad = swarmbus("logs", str(tmp_path / "run.mcap"), "--node", "nope")
    assert bad.returncode == 2 and "nodes with logs: home, recorder, walk" in " ".join(bad.stderr.split())
