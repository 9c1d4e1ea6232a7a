"""CLI conventions (docs/cli.md): --version, shell completion, --json on every command that prints results,
help texts as written, exit codes 0 / 1 / 2 / 130 (Ctrl-C during start-up too), bad --kind refused."""

from __future__ import annotations

import json
import signal
import subprocess
import textwrap
import time
from importlib.metadata import version
from pathlib import Path

import pytest
from support.cli import SWARMBUS, alive, children_of, cli_env, start_swarmbus, swarmbus

from swarmbus.cli import EXIT_CODES
from swarmbus.contract.messages import Swarm, encode
from swarmbus.contract.plugin import KINDS
from swarmbus.record.mcap_file import McapRecorder
from swarmbus.runtime.bus import free_port

ROOT = Path(__file__).resolve().parents[1]


def one_line(text: str) -> str:
    return " ".join(text.split())


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    """A small real recording: 20 swarm messages 0.1 s apart, moving 5 um a step."""
    path = tmp_path / "bare.mcap"
    rec = McapRecorder(path)
    for i in range(20):
        rec.write("swarm", encode(Swarm(stamp_ns=i * 100_000_000, x_um=5.0 * i, y_um=1.0)), i)
    rec.finish()
    return path


def test_version_prints_the_installed_version() -> None:
    out = swarmbus("--version", check=True)
    assert out.stdout.strip() == f"swarmbus {version('swarmbus')}"


def test_shell_completion_script_and_completions() -> None:
    # typer finds the shell among the parent processes, as a user's shell is: run from bash, not from however the
    # test itself was started (under setsid no shell is an ancestor, and the script is refused); "; exit" keeps
    # bash from exec'ing a lone command, which would take bash out of the process tree
    script = subprocess.run(["bash", "-c", f"'{SWARMBUS}' --show-completion; exit $?"], capture_output=True, text=True,
                            timeout=60, env=cli_env())
    assert script.returncode == 0, script.stderr
    assert "complete -o default -F _swarmbus_completion swarmbus" in script.stdout
    env = {"_SWARMBUS_COMPLETE": "complete_bash", "COMP_WORDS": "swarmbus re", "COMP_CWORD": "1"}
    words = swarmbus(env=env, check=True).stdout.split()
    assert sorted(words) == ["record", "replay", "report"]
    env = {"_SWARMBUS_COMPLETE": "complete_bash", "COMP_WORDS": "swarmbus up --", "COMP_CWORD": "2"}
    assert {"--host", "--duration", "--record", "--port"} <= set(swarmbus(env=env, check=True).stdout.split())


@pytest.mark.parametrize("args, kept", [
    (["up", "--help"], "Run only this host's nodes ([hosts.NAME])."),
    (["router", "--help"], "Take [zenoh] (TLS, access control) from this profile."),
    (["router", "--help"], "With --profile: also merge [hosts.NAME.zenoh]."),
])
def test_help_texts_keep_their_brackets(args: list[str], kept: str) -> None:
    out = swarmbus(*args, check=True)
    assert kept in one_line(out.stdout)


def test_plugins_kind_is_checked() -> None:
    out = swarmbus("plugins", "--kind", "nope")
    assert out.returncode == 2 and out.stdout == ""
    message = one_line(out.stderr)
    assert 'unknown kind "nope"' in message and f"Known kinds: {', '.join(KINDS)}." in message
    assert "Did you mean \"planner\"" in one_line(swarmbus("plugins", "--kind", "plannr").stderr)
    listed = json.loads(swarmbus("plugins", "--kind", "planner", "--json", check=True).stdout)
    assert listed and {p["kind"] for p in listed} == {"planner"}
    assert {"orrt_star", "rrt_star", "visgraph"} <= {p["name"] for p in listed}


def test_report_json_holds_every_metric(recording: Path, tmp_path: Path) -> None:
    out = swarmbus("report", str(recording), "--json", "--out", str(tmp_path / "figs"), check=True)
    data = json.loads(out.stdout)  # stdout is the JSON document alone
    assert data["run"] == str(recording) and data["truncated"] is False
    assert data["metrics"]["trajectory_length_um"]["value"] == pytest.approx(95.0)
    assert data["metrics"]["trajectory_length_um"]["unit"] == "um"
    assert any("'path'" in p for p in data["problems"])
    assert data["figures"] and all(Path(f).exists() for f in data["figures"])
    table = swarmbus("report", str(recording), "--no-figures", check=True)
    assert "executed trajectory length" in table.stdout


def test_record_info_json(recording: Path) -> None:
    data = json.loads(swarmbus("record", "info", str(recording), "--json", check=True).stdout)
    assert data["truncated"] is False
    assert data["topics"] == [{"topic": "swarm", "schema": "swarmbus.Swarm", "messages": 20,
                               "first_s": 0.0, "last_s": pytest.approx(1.9)}]


def test_doctor_json_on_a_one_host_profile(tmp_path: Path) -> None:
    profile = tmp_path / "one.toml"
    profile.write_text(textwrap.dedent(f"""
        rig = "doc{free_port()}"
        [zenoh]
        listen.endpoints = ["tcp/127.0.0.1:{free_port()}"]
        [nodes.path]
        plugin = "fixed_path"
    """))
    out = swarmbus("doctor", str(profile), "--json", "--wait", "1")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["passed"] is True and data["rig"].startswith("doc")
    assert {c["status"] for c in data["checks"]} <= {"ok", "warn"}
    assert any(c["name"].startswith("listen tcp/127.0.0.1:") and c["status"] == "ok" for c in data["checks"])


def test_usage_and_input_errors_exit_2() -> None:
    assert swarmbus("up", "--no-such-option", "x.toml").returncode == 2
    assert swarmbus("check", str(ROOT / "profiles" / "nope.toml")).returncode == 2
    assert swarmbus("report").returncode == 2


def test_the_documented_exit_codes_are_the_cli_s() -> None:
    text = (ROOT / "docs" / "cli.md").read_text()
    for code, meaning in EXIT_CODES.items():
        assert f"| {code} | {meaning}" in text, (code, meaning)


# --- Ctrl-C: exit 130 whenever it comes, and nothing left running ------------------------------------------
TWO_HOSTS = """
rig = "int{pa}"
[clock]
mode = "wall"
[world]
name = "open"
[hosts.a]
preflight = true
preflight_wait_s = 120
record = false
zenoh.listen.endpoints = ["tcp/127.0.0.1:{pa}"]
[hosts.b]
zenoh.listen.endpoints = ["tcp/127.0.0.1:{pb}"]
zenoh.connect.endpoints = ["tcp/127.0.0.1:{pa}"]
[nodes.path]
plugin = "fixed_path"
host = "a"
[nodes.controller]
plugin = "sm"
host = "b"
"""

ONE_HOST = """
rig = "int{port}"
[clock]
mode = "wall"
[world]
name = "open"
[nodes.path]
plugin = "fixed_path"
[nodes.controller]
plugin = "sm"
"""


def wait_for_line(proc: subprocess.Popen[str], text: str, timeout_s: float = 60.0) -> str:
    """Read stderr until a line holds ``text``; return what was read."""
    assert proc.stderr is not None
    seen = ""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen += line
        if text in line:
            return seen
    raise AssertionError(f"{text!r} never came; stderr so far:\n{seen}")


@pytest.mark.slow
def test_ctrl_c_during_the_preflight_wait_exits_130_at_once(tmp_path: Path) -> None:
    profile = tmp_path / "two.toml"
    profile.write_text(TWO_HOSTS.format(pa=free_port(), pb=free_port()))
    host = start_swarmbus("up", str(profile), "--host", "a", cwd=tmp_path)
    wait_for_line(host, "pre-flight: checking the rig")
    time.sleep(1.0)  # inside the wait for host b, which never comes
    t0 = time.monotonic()
    host.send_signal(signal.SIGINT)
    _, err = host.communicate(timeout=30)
    assert host.returncode == 130, err
    assert time.monotonic() - t0 < 5.0  # not the 120 s the pre-flight would wait for host b
    assert "interrupted" in err and "Traceback" not in err and "pre-flight check failed" not in err
    assert not list(tmp_path.glob("**/path.log")), "a node was started although the run was interrupted"


@pytest.mark.slow
def test_ctrl_c_while_the_nodes_start_exits_130_and_leaves_no_process(tmp_path: Path) -> None:
    port = free_port()
    profile = tmp_path / "one.toml"
    profile.write_text(ONE_HOST.format(port=port))
    host = start_swarmbus("up", str(profile), "--port", str(port), "--record", str(tmp_path / "r.mcap"))
    nodes: set[int] = set()
    deadline = time.monotonic() + 60
    while not nodes and host.poll() is None and time.monotonic() < deadline:
        nodes = children_of(host.pid)  # the first node process exists: the host is starting its nodes
        time.sleep(0.005)
    assert nodes, "the host started no node"
    host.send_signal(signal.SIGINT)
    deadline = time.monotonic() + 30
    while host.poll() is None and time.monotonic() < deadline:
        nodes |= children_of(host.pid)  # every node it started, also those it spawned after the signal
        time.sleep(0.02)
    _, err = host.communicate(timeout=5)
    assert host.returncode == 130, err
    assert "nodes ready after" not in err, "the interrupt came after start-up; this test wants it during"
    assert "interrupted" in err and "Traceback" not in err
    time.sleep(0.2)
    assert not alive(nodes), "node processes outlived their host"


@pytest.mark.slow
def test_status_json_lists_the_nodes_of_a_running_host(tmp_path: Path) -> None:
    port = free_port()
    profile = tmp_path / "one.toml"
    profile.write_text(ONE_HOST.format(port=port) + f'[zenoh]\nlisten.endpoints = ["tcp/127.0.0.1:{port}"]\n')
    host = start_swarmbus("up", str(profile), "--record", str(tmp_path / "r.mcap"))
    deadline = time.monotonic() + 60
    while True:
        out = swarmbus("status", str(profile), "--json", "--window", "1")
        data = json.loads(out.stdout) if out.stdout else {}
        running = out.returncode == 0 and all(n["state"] == "running" for n in data["nodes"])
        if running or time.monotonic() > deadline or host.poll() is not None:
            break  # (nodes still starting count as present too, with exit code 0)
        time.sleep(0.5)
    assert out.returncode == 0, (out.stdout, out.stderr, host.poll() is not None and host.communicate())
    nodes = {n["node"]: n for n in data["nodes"]}
    assert {"path", "controller"} <= set(nodes) and data["missing"] == []
    assert nodes["path"]["plugin"] == "fixed_path" and nodes["path"]["state"] == "running"
    assert data["endpoint"] == f"tcp/127.0.0.1:{port}"
    host.send_signal(signal.SIGINT)
    host.communicate(timeout=30)
    gone = swarmbus("status", str(profile), "--json", "--window", "0.5")
    assert gone.returncode != 0  # nothing answers once the host is gone


@pytest.mark.slow
def test_compare_json_has_medians_intervals_and_paired_tests(tmp_path: Path) -> None:
    pair = [str(ROOT / "profiles" / "ab" / f"circle-{c}.toml") for c in ("sm", "pid")]
    out = swarmbus("compare", *pair, "--seeds", "2", "--duration", "1", "--jobs", "2", "--out", str(tmp_path),
                   "--json", timeout=600)
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert [v["label"] for v in data["variants"]] == ["circle-sm", "circle-pid"] and data["seeds"] == [1, 2]
    assert Path(data["report"]).exists() and data["failed"] == []
    error = next(m for m in data["metrics"] if m["key"] == "error_mean_um")
    sm, pid = error["stats"]["circle-sm"], error["stats"]["circle-pid"]
    assert sm["n"] == pid["n"] == 2 and sm["ci_low"] <= sm["median"] <= sm["ci_high"]
    assert error["vs_baseline"]["circle-pid"]["n"] == 2 and 0 <= error["vs_baseline"]["circle-pid"]["p"] <= 1
