"""The emergency stop over a real bus: `swarmbus estop` switches the coil off and keeps it off while the
controller keeps sending, until a person clears it."""

from __future__ import annotations

import signal
import subprocess
import textwrap
import time

import pytest
from conftest import SWARMBUS
from support.watch import Watch

PROFILE = """
rig = "estopbus"
seed = 1
[clock]
mode = "wall"
[nodes.walk]
plugin = "walker"
[nodes.home]
plugin = "homing"
[nodes.coil]
plugin = "coil"
rate_hz = 50.0
[nodes.coil.params]
watchdog_s = 0.3
"""


def field_on(coil: dict) -> bool:
    return coil["enabled"] and any(coil["currents_A"])


@pytest.mark.slow
def test_estop_latches_the_field_off_until_cleared(walker_dist, tmp_path, port):
    profile = tmp_path / "rig.toml"
    profile.write_text(textwrap.dedent(PROFILE))
    hub = ["--connect", f"tcp/127.0.0.1:{port}"]
    host = subprocess.Popen([SWARMBUS, "up", str(profile), "--duration", "120", "--port", str(port),
                             "--record", str(tmp_path / "run.mcap")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    watch = Watch(port, "estopbus", ("coil", "command"))
    try:
        assert watch.wait_for("coil", field_on, 60), "the field came on before the e-stop"
        latched = subprocess.run([SWARMBUS, "estop", str(profile), *hub, "--reason", "test"], capture_output=True,
                                 text=True, timeout=30)
        assert latched.returncode == 0 and "E-STOP latched" in latched.stdout and "local" in latched.stdout, latched
        # The bound the product promises: off within one coil tick of the latch reaching the rig; 0.5 s here
        # after the command confirmed it is a scheduling margin. The controller never stops sending.
        time.sleep(0.5)
        watch.clear()
        time.sleep(2.0)
        held = list(watch.seen["coil"])
        assert len(held) >= 10 and all(c["currents_A"] == [0.0, 0.0, 0.0] and not c["enabled"]
                                       and c["reason"] == "e-stop latched: test" for c in held)
        assert sum(1 for c in watch.seen["command"] if c["enabled"]) >= 10
        cleared = subprocess.run([SWARMBUS, "estop", str(profile), *hub, "--clear"], capture_output=True,
                                 text=True, timeout=30)
        assert cleared.returncode == 0 and "cleared" in cleared.stdout, cleared
        watch.clear()
        assert watch.wait_for("coil", field_on, 10), "the field follows commands again once cleared"
    finally:
        watch.close()
        host.send_signal(signal.SIGINT)
        out, _ = host.communicate(timeout=60)
    assert "E-STOP latched" in out and "e-stop cleared" in out


@pytest.mark.parametrize(("verb", "advice"), [("estop", "hardware stop"), ("status", "swarmbus router")])
def test_a_tool_without_a_hub_names_the_endpoint_and_what_to_do(port, verb, advice):
    done = subprocess.run([SWARMBUS, verb, "--connect", f"tcp/127.0.0.1:{port}"], capture_output=True, text=True,
                          timeout=30)
    assert done.returncode == 2, done
    assert f"swarmbus {verb}: no hub answers at tcp/127.0.0.1:{port}" in done.stderr and advice in done.stderr
    assert "Traceback" not in done.stderr
