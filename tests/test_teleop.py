"""Manual override: `swarmbus teleop` in a real terminal (a pty) takes control of the coil from the automatic
controller over a real bus, steers it, and hands control back, all without a restart."""

from __future__ import annotations

import os
import signal
import subprocess
import textwrap
import time

import pytest
from conftest import SWARMBUS
from support.watch import Watch
from swarmbus_plugins.teleop.node import manual_command

from swarmbus.cli.teleop import Steering, split_keys, stick_steering
from swarmbus.contract.messages import Manual

PROFILE = """
rig = "teleopbus"
seed = 1
[clock]
mode = "wall"
[nodes.walk]
plugin = "walker"
[nodes.home]
plugin = "homing"
[nodes.teleop]
plugin = "teleop"
[nodes.coil]
plugin = "coil"
rate_hz = 50.0
"""


def test_keys_steer_and_control_is_taken_and_handed_back() -> None:
    s = Steering()
    assert split_keys("m\x1b[D\x1b[A ") == ["manual", "left", "up", "field"]
    for key in split_keys("m\x1b[D\x1b[A "):
        s.press(key)
    assert (s.active, s.drive, s.alpha_deg, s.gamma_deg) == (True, True, 15.0, 25.0)
    s.press("manual")
    assert not s.active and not s.drive and not s.press("quit")
    assert stick_steering(0.1, 0.1) == (0.0, False, 0.0)
    alpha, drive, share = stick_steering(0.0, -1.0)  # stick pushed up: +y
    assert alpha == 90.0 and drive and share == 1.0


def test_a_silent_person_keeps_control_but_not_the_field() -> None:
    m = Manual(stamp_ns=0, alpha_d_rad=1.0, gamma_v_rad=2.0, drive=True, active=True)
    assert manual_command(m, 0.1, 0.5, 1.0) == (True, True, 1.0)  # pitch clipped to the swarm's gamma_m
    assert manual_command(m, 0.6, 0.5, 1.0) == (True, False, 1.0)
    assert manual_command(None, 0.0, 0.5, 1.0)[0] is False


@pytest.mark.slow
def test_teleop_takes_control_without_a_restart(walker_dist, tmp_path, port) -> None:
    profile = tmp_path / "rig.toml"
    profile.write_text(textwrap.dedent(PROFILE))
    host = subprocess.Popen([SWARMBUS, "up", str(profile), "--duration", "120", "--port", str(port),
                             "--record", str(tmp_path / "run.mcap")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    watch = Watch(port, "teleopbus", ("coil", "mode", "manual"))
    master, slave = os.openpty()
    cli = None
    try:
        def obeys(node: str):  # the coil's field follows that node's commands
            return lambda c: c["enabled"] and any(c["currents_A"]) and c["parents"][0].startswith(f"{node}/")

        assert watch.wait_for("coil", obeys("home"), 60), "the automatic controller drives first"
        cli = subprocess.Popen([SWARMBUS, "teleop", str(profile), "--connect", f"tcp/127.0.0.1:{port}"],
                               stdin=slave, stdout=slave, stderr=slave)
        assert watch.wait_for("manual", lambda m: not m["active"], 60), "the client joined the bus"
        os.write(master, b"m")
        assert watch.wait_for("mode", lambda m: m["controller"] == "teleop", 10), "teleop took control"
        time.sleep(0.5)
        watch.clear()
        time.sleep(1.0)
        assert watch.seen["coil"] and all(not c["enabled"] for c in watch.seen["coil"]), \
            "taking control does not start the field, and the automatic commands no longer count"
        os.write(master, b" ")
        assert watch.wait_for("coil", obeys("teleop"), 10), "the person's field"
        os.write(master, b"m")
        assert watch.wait_for("mode", lambda m: m["controller"] == "", 10)
        watch.clear()
        assert watch.wait_for("coil", obeys("home"), 10), "handed back: the automatic controller drives again"
        os.write(master, b"q")
        assert cli.wait(timeout=20) == 0
    finally:
        watch.close()
        if cli is not None and cli.poll() is None:
            cli.kill()
        os.close(master)
        os.close(slave)
        host.send_signal(signal.SIGINT)
        host.communicate(timeout=60)


def test_teleop_needs_a_terminal_and_a_teleop_node(tmp_path) -> None:
    done = subprocess.run([SWARMBUS, "teleop"], stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "needs a terminal" in done.stderr
