"""A node's ``latency_s`` under the sim clock: its messages come out that much later, deterministically."""

from __future__ import annotations

import json
import textwrap
from collections import Counter
from pathlib import Path

import pytest
from support.cli import swarmbus

from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError
from swarmbus.record.mcap_file import read_recording
from swarmbus.runtime.schedule import take_expected

LOOP = """
rig = "lat"
seed = 5
[clock]
mode = "sim"
step_s = 0.1
[world]
name = "open"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 0
camera_fps = 0.0
command_latency_s = {command_latency}
[nodes.detector]
plugin = "truth"
latency_s = {latency}
[nodes.detector.params]
noise_um = 2.0
[nodes.path]
plugin = "fixed_path"
[nodes.path.params]
shape = "circle"
radius_um = 400.0
[nodes.controller]
plugin = "sm"
"""


def run(tmp_path: Path, port: int, latency: float, name: str, command_latency: float = 0.3) -> list:
    prof = tmp_path / f"{name}.toml"
    prof.write_text(textwrap.dedent(LOOP.format(latency=latency, command_latency=command_latency)))
    rec = tmp_path / f"{name}.mcap"
    swarmbus("up", str(prof), "--duration", "3", "--record", str(rec), "--port", str(port), check=True)
    return read_recording(rec).messages


def truths_before(messages: list, topic: str) -> dict[int, int]:
    """For each message of ``topic`` (by stamp): how many truth messages the recorder had received before it."""
    seen, out = 0, {}
    for m in messages:
        if m.topic == "truth":
            seen += 1
        elif m.topic == topic:
            out[m.data["stamp_ns"]] = seen
    return out


@pytest.mark.slow
@pytest.mark.parametrize("latency, steps", [(0.0, 0), (0.2, 2)])
def test_a_nodes_messages_are_published_latency_s_after_their_tick(tmp_path, port, latency, steps):
    messages = run(tmp_path, port, latency, "run")
    before = truths_before(messages, "swarm")
    assert len(before) >= 25
    for stamp_ns, n in before.items():
        tick = round(stamp_ns / 1e8)  # the clock step the detection was made at
        # Made from the truth of step `tick`; published at step tick + steps, after that step's truth or with it.
        assert tick + steps <= n <= tick + steps + 1, (stamp_ns, n)
    # The controller answers each detection when it arrives; its command keeps the detection's stamp.
    commands = truths_before(messages, "command")
    assert all(commands[s] >= before[s] for s in before if s in commands)
    assert "arrived when the physics" not in (tmp_path / "run.logs" / "sim.log").read_text()


@pytest.mark.slow
def test_the_simulator_warns_when_commands_come_later_than_their_latency(tmp_path, port):
    run(tmp_path, port, 0.2, "late", command_latency=0.1)
    log = (tmp_path / "late.logs" / "sim.log").read_text()
    assert log.count("arrived when the physics") == 1 and "command_latency_s" in log


@pytest.mark.slow
def test_latency_runs_are_deterministic_and_differ_from_the_ideal_rig(tmp_path, port):
    def payloads(msgs: list) -> list[str]:
        return sorted(json.dumps(m.data, sort_keys=True) for m in msgs if m.topic in ("swarm", "command", "truth"))

    first = payloads(run(tmp_path, port, 0.2, "a"))
    assert first == payloads(run(tmp_path, port, 0.2, "b"))
    assert first != payloads(run(tmp_path, port, 0.0, "c"))


@pytest.mark.parametrize("value", [0.15, -0.1, "fast", True])
def test_latency_must_be_whole_clock_steps(tmp_path, value):
    text = LOOP.format(latency=json.dumps(value), command_latency=0.3)
    prof = tmp_path / "bad.toml"
    prof.write_text(textwrap.dedent(text))
    with pytest.raises(SwarmbusError) as err:
        load_profile(prof)
    message = str(err.value)
    assert str(prof) in message and "nodes.detector.latency_s" in message and "whole number of clock steps" in message
    out = swarmbus("check", str(prof))
    assert out.returncode == 2 and "Traceback" not in out.stderr


def test_latency_is_kept_as_whole_steps(tmp_path):
    prof = tmp_path / "ok.toml"
    prof.write_text(textwrap.dedent(LOOP.format(latency=0.30000000001, command_latency=0.3)))
    assert load_profile(prof).nodes["detector"].latency_s == pytest.approx(0.3)


def test_a_tick_takes_only_the_messages_it_counts():
    pending = [("swarm", b"1"), ("path", b"p1"), ("swarm", b"2"), ("swarm", b"3")]
    delivered: Counter[str] = Counter({"swarm": 1})  # one swarm message went to an earlier tick
    batch, rest = take_expected(pending, {"swarm": 3, "path": 1}, delivered)
    assert batch == [("swarm", b"1"), ("path", b"p1"), ("swarm", b"2")]
    assert rest == [("swarm", b"3")]  # arrived early, for a later tick
    assert delivered == {"swarm": 3, "path": 1}


@pytest.mark.slow
def test_the_wall_clock_keeps_any_latency_and_says_it_ignores_it(tmp_path, port):
    prof = tmp_path / "wall.toml"
    prof.write_text(textwrap.dedent(LOOP.format(latency=0.15, command_latency=0.0)).replace('mode = "sim"',
                                                                                            'mode = "wall"'))
    assert load_profile(prof).nodes["detector"].latency_s == 0.15
    out = swarmbus("up", str(prof), "--duration", "1", "--record", str(tmp_path / "w.mcap"), "--port", str(port),
                  check=True)
    assert "nodes.detector.latency_s applies under the sim clock only" in " ".join(out.stderr.split())
