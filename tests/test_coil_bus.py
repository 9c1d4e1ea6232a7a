"""The coil's watchdog over a real bus: when commands stop, the field is off within watchdog_s."""

from __future__ import annotations

import textwrap

import pytest
from support.cli import swarmbus

from swarmbus.record.mcap_file import read_recording

pytestmark = pytest.mark.slow

WATCHDOG_S = 0.3
RATE_HZ = 100.0
#: docs/safety.md: the margin a loaded machine may add to the watchdog (one scheduling slice).
SCHEDULING_SLICE_S = 0.25

PROFILE = """
rig = "coilbus"
seed = 1
[clock]
mode = "wall"
[policy]
on_crash = "restart"
max_restarts = 1
backoff_s = 30.0
[nodes.walk]
plugin = "walker"
[nodes.walk.params]
crash_after = 15
[nodes.home]
plugin = "homing"
[nodes.coil]
plugin = "coil"
rate_hz = 100.0
[nodes.coil.params]
watchdog_s = 0.3
"""


def test_watchdog_turns_the_field_off_when_commands_stop(walker_dist, tmp_path, port):
    profile = tmp_path / "coil.toml"
    profile.write_text(textwrap.dedent(PROFILE))
    record = tmp_path / "run.mcap"
    # The walker dies after 1.5 s and is restarted only after 30 s, so commands stop while everything else runs.
    out = swarmbus("up", str(profile), "--duration", "4", "--record", str(record), "--port", str(port), timeout=60)
    err = " ".join(out.stderr.split())
    assert "node 'walk' (plugin walker) crashed" in err and "restarting 'walk' in 30.0 s" in err, out.stderr
    rec = read_recording(record)
    commands = rec.topic("command")
    coil = rec.topic("coil")
    assert len(commands) >= 10
    last_command_ns = max(m.data["wall_ns"] for m in commands)
    on_after = [m for m in coil if m.data["enabled"] and m.data["wall_ns"] > last_command_ns]
    off = [m for m in coil if not m.data["enabled"] and m.data["wall_ns"] > last_command_ns]
    assert on_after and off, "the field was on while commands came, and went off after"
    first_off_s = (min(m.data["wall_ns"] for m in off) - last_command_ns) / 1e9
    # Not before the watchdog time (less a tick), and within the bound docs/safety.md promises: watchdog_s
    # plus one tick plus one scheduling slice of a loaded machine. tools/bench_watchdog.py measures the
    # tight figure.
    assert WATCHDOG_S - 1 / RATE_HZ <= first_off_s <= WATCHDOG_S + 1 / RATE_HZ + SCHEDULING_SLICE_S
    assert off[0].data["reason"].startswith("watchdog")
    assert all(m.data["currents_A"] == [0.0, 0.0, 0.0] for m in off)
    assert not any(m.data["enabled"] for m in coil if m.data["wall_ns"] > min(x.data["wall_ns"] for x in off))
