"""profiles/rig/secured.toml over a real bus: Zenoh authentication and access control keep every session
but the rig's own out of `command`, `coil` and `@sys`; an intruder's command never reaches the coil."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh
from conftest import SWARMBUS

from swarmbus.contract.messages import Command, encode
from swarmbus.record.mcap_file import read_recording
from swarmbus.runtime.bus import make_config

PROFILE = Path(__file__).resolve().parents[1] / "profiles" / "rig" / "secured.toml"


def client(port: int, user: str | None = None, password: str | None = None) -> zenoh.Session:
    settings: dict[str, Any] = {"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
                                "scouting": {"multicast": {"enabled": False}}}
    if user is not None:
        settings["transport"] = {"auth": {"usrpwd": {"user": user, "password": password}}}
    return zenoh.open(make_config(settings))


def intruder_command(source: str) -> bytes:
    msg = Command(stamp_ns=time.time_ns(), alpha_d_rad=3.0, gamma_v_rad=1.2, enabled=True)
    msg.source, msg.seq = source, 1
    return encode(msg)


@pytest.fixture(scope="module")
def secured_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("secured")
    shutil.copy(PROFILE, d / "secured.toml")
    (d / "credentials").mkdir(mode=0o700)
    (d / "credentials" / "lab-users.txt").write_text("lab-rig:rig-pass-3f9a\nlab-viewer:viewer-pass-77c1\n")
    from swarmbus.runtime.bus import free_port

    port = free_port()
    proc = subprocess.Popen([SWARMBUS, "up", str(d / "secured.toml"), "--duration", "300", "--record",
                             str(d / "run.mcap"), "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    out: dict[str, Any] = {"refused": []}
    seen: list[dict[str, Any]] = []
    try:
        deadline = time.monotonic() + 60
        while True:  # the viewer may connect once the hub is up
            try:
                viewer = client(port, "lab-viewer", "viewer-pass-77c1")
                break
            except zenoh.ZError:
                assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()[1]
                time.sleep(0.3)
        with viewer:
            viewer.declare_subscriber("swarmbus/lab/coil", lambda s: seen.append(json.loads(s.payload.to_bytes())))
            while not seen:
                assert time.monotonic() < deadline and proc.poll() is None, "the coil never published"
                time.sleep(0.2)
            for user, password in ((None, None), ("lab-rig", "a-guess"), ("nobody", "x")):
                try:
                    client(port, user, password).close()
                except zenoh.ZError:
                    out["refused"].append(user)
            for _ in range(50):  # the viewer, authenticated but read-only, tries to steer and to stop the rig
                viewer.put("swarmbus/lab/command", intruder_command("intruder"), attachment=b"intruder:1")
                viewer.put("swarmbus/lab/@sys/stop", json.dumps({"node": "intruder", "reason": "hijack"}).encode())
                time.sleep(0.02)
            heard: list[str] = []  # commands routed through the hub, as the viewer may read them
            viewer.declare_subscriber("swarmbus/lab/command",
                                      lambda s: heard.append(json.loads(s.payload.to_bytes()).get("source", "")))
            with client(port, "lab-rig", "rig-pass-3f9a") as insider:  # the same put with the rig's own user
                until = time.monotonic() + 15  # its route through the hub takes a moment on a busy machine
                while "insider" not in heard and time.monotonic() < until:
                    insider.put("swarmbus/lab/command", intruder_command("insider"), attachment=b"insider:1")
                    time.sleep(0.3)
                time.sleep(0.5)
            # the doctor, run beside the secured rig, asks through its hub as the rig's own user
            (d / "doctor.toml").write_text(f'extends = "secured.toml"\n[zenoh.listen]\n'
                                           f'endpoints = ["tcp/127.0.0.1:{port}"]\n')
            out["doctor"] = subprocess.run([SWARMBUS, "doctor", str(d / "doctor.toml"), "--json"], capture_output=True,
                                           text=True, timeout=60)
        out["viewer_saw_coil"] = len(seen)
        out["ran_on"] = proc.poll() is None  # the viewer's @sys/stop, seconds ago, did not stop it
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    out["code"], out["err"] = proc.returncode, " ".join(err.split())
    out["rec"] = read_recording(d / "run.mcap")
    return out


def test_sessions_without_the_rigs_credentials_cannot_connect(secured_run: dict[str, Any]) -> None:
    assert secured_run["refused"] == [None, "lab-rig", "nobody"]


def test_a_viewer_reads_the_rig_but_its_commands_and_stop_are_refused(secured_run: dict[str, Any]) -> None:
    assert secured_run["viewer_saw_coil"] > 10
    assert secured_run["ran_on"], secured_run["err"]
    assert secured_run["code"] == 130 and "run ended: interrupted" in secured_run["err"], secured_run["err"]
    rec = secured_run["rec"]
    sources = {m.data["source"] for m in rec.topic("command")}
    assert "controller" in sources and "intruder" not in sources
    assert not any(p.startswith("intruder/") for m in rec.topic("coil") for p in m.data["parents"])
    assert not any(m.data["sender"].startswith("intruder") for m in rec.topic("dropped"))


def test_the_rigs_own_user_may_command_which_shows_the_refusal_is_the_access_control(secured_run) -> None:
    assert "insider" in {m.data["source"] for m in secured_run["rec"].topic("command")}


def test_the_doctor_checks_a_running_secured_rig_with_the_rigs_credentials(secured_run) -> None:
    done = secured_run["doctor"]
    assert done.returncode == 0, done.stdout + done.stderr
    checks = json.loads(done.stdout)["checks"]
    assert not [c for c in checks if c["status"] == "fail"], checks
