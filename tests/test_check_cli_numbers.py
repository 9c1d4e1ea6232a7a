"""The command line's numbers: every numeric option of every verb refuses NaN, infinity and values out of range
with a usage error naming the option (exit code 2, no traceback); ``swarmbus plan`` refuses points outside the
world and exits 1, with the reason, whenever it finds no path."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import typer
from conftest import run_cli
from hypothesis import given, settings
from hypothesis import strategies as st
from support.inprocess import cli_in_process

from swarmbus.cli.options import finite
from swarmbus.config.registry import registry
from swarmbus.config.world_source import open_world

PROFILE = """rig = "n"
[clock]
mode = "sim"
[world]
name = "open"
[nodes.det]
plugin = "truth"
"""

#: (arguments, the option named, a fragment of what is allowed)
BAD = [
    (["up", "P", "--port", "0"], "'--port'", "greater than or equal to 1"),
    (["up", "P", "--port", "99999"], "'--port'", "less than or equal to 65535"),
    (["up", "P", "--duration", "nan"], "'--duration'", "finite number > 0"),
    (["up", "P", "--duration", "-5"], "'--duration'", "finite number > 0"),
    (["up", "P", "--duration", "inf"], "'--duration'", "finite number > 0"),
    (["replay", "R", "--speed", "nan"], "'--speed'", "finite number >= 0"),
    (["replay", "R", "--speed", "-1"], "'--speed'", ">= 0"),
    (["replay", "R", "--port", "70000"], "'--port'", "65535"),
    (["router", "--duration", "inf"], "'--duration'", "finite"),
    (["compare", "P", "P", "--seeds", "0"], "'--seeds'", "1"),
    (["compare", "P", "P", "--jobs", "0"], "'--jobs'", "1"),
    (["compare", "P", "P", "--first-seed", "-1"], "'--first-seed'", "0"),
    (["compare", "P", "P", "--duration", "nan"], "'--duration'", "finite"),
    (["sweep", "P", "--vary", "seed=1,2", "--duration", "-1"], "'--duration'", "> 0"),
    (["sweep", "P", "--vary", "seed=1,2", "--seeds", "0"], "'--seeds'", "1"),
    (["status", "--window", "inf"], "'--window'", "finite"),
    (["status", "--window", "0"], "'--window'", "> 0"),
    (["doctor", "P", "--wait", "nan"], "'--wait'", "finite"),
    (["logs", "R", "--tail", "-1"], "'--tail'", "0"),
    (["report", "R", "--speed-window", "nan"], "'--speed-window'", "finite"),
    (["report", "R", "--speed-window", "0"], "'--speed-window'", "> 0"),
    (["bench", "planners", "--c-h", "nan"], "'--c-h'", "finite"),
    (["bench", "planners", "--swarm-length-um", "inf"], "'--swarm-length-um'", "finite"),
    (["bench", "planners", "--seeds", "0"], "'--seeds'", "1"),
    (["world", "show", "open", "--um-per-px", "inf"], "'--um-per-px'", "finite"),
    (["world", "show", "open", "--um-per-px", "nan"], "'--um-per-px'", "finite"),
    (["world", "show", "open", "--buffer-um", "nan"], "'--buffer-um'", "finite"),
    (["world", "show", "m.png", "--image-um-per-px", "inf"], "'--image-um-per-px'", "finite"),
    (["plan", "--world", "open", "--start", "1,1", "--goal", "2,2", "--swarm-length-um", "nan"],
     "'--swarm-length-um'", "finite"),
    (["certs", "out", "--days", "0"], "'--days'", "1"),
]


@pytest.mark.parametrize("args, option, allowed", BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_numbers_are_usage_errors(tmp_path: Path, args: list[str], option: str, allowed: str,
                                      capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "P").write_text(PROFILE)
    (tmp_path / "R").write_bytes(b"")
    out = cli_in_process(args, tmp_path, capsys, monkeypatch)
    message = " ".join(out.stderr.split())
    assert out.returncode == 2, (out.returncode, message)
    assert f"Invalid value for {option}" in message and allowed in message, message
    assert "Traceback" not in message
    assert not (tmp_path / "runs").exists() and not (tmp_path / "out").exists()


def test_a_bad_port_is_refused_by_the_real_command(tmp_path: Path) -> None:
    (tmp_path / "P").write_text(PROFILE)
    out = run_cli("up", str(tmp_path / "P"), "--port", "99999", cwd=tmp_path)
    assert out.returncode == 2 and "Invalid value for '--port'" in out.stderr and "Traceback" not in out.stderr


WORLD = """size_um = [2000, 1200]
[[walls]]
rect = [600, 0, 700, 800]
"""


@pytest.fixture
def world(tmp_path: Path) -> Path:
    path = tmp_path / "w.toml"
    path.write_text(WORLD)
    return path


@pytest.mark.parametrize("start, goal, fragment", [
    ("250,250", "5000,5000", "--goal '5000,5000' lies outside the world 'w': a point must lie inside 0..2000 x 0..1200"),
    ("-1,250", "1750,250", "--start '-1,250' lies outside the world"),
    ("nan,1", "1750,250", "--start 'nan,1': both coordinates must be finite"),
    ("250,250", "1750,inf", "--goal '1750,inf': both coordinates must be finite"),
])
def test_plan_refuses_points_outside_the_world(world: Path, start: str, goal: str, fragment: str,
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    for extra in ([], ["--json"]):
        out = cli_in_process(["plan", "--world", str(world), "--start", start, "--goal", goal, *extra],
                             world.parent, capsys, monkeypatch)
        assert out.returncode == 2 and fragment in " ".join(out.stderr.split()), out.stderr
        assert out.stdout == ""


@pytest.mark.parametrize("planner", ["orrt_star", "visgraph"])
def test_plan_failure_exits_1_with_the_reason(world: Path, planner: str, capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    args = ["plan", "--world", str(world), "--start", "650,400", "--goal", "1750,250", "--planner", planner]
    out = cli_in_process([*args, "--json"], world.parent, capsys, monkeypatch)
    result = json.loads(out.stdout)
    assert out.returncode == 1 and result["success"] is False
    assert "the start (650.0, 400.0) um lies in a wall" in result["reason"]
    out = cli_in_process(args, world.parent, capsys, monkeypatch)
    assert out.returncode == 1
    assert "no path" in out.stdout and "the start (650.0, 400.0) um lies in a wall" in " ".join(out.stdout.split())


def test_plan_success_still_exits_0(world: Path, capsys: pytest.CaptureFixture[str],
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    out = cli_in_process(["plan", "--world", str(world), "--start", "250,250", "--goal", "1750,250", "--json",
                          "--planner", "visgraph"], world.parent, capsys, monkeypatch)
    assert out.returncode == 0 and json.loads(out.stdout)["success"] and json.loads(out.stdout)["reason"] == ""


def test_plan_once_fails_with_a_reason_for_a_point_outside_the_world(world: Path) -> None:
    w = open_world(str(world))
    planner = registry().plugins["orrt_star"].cls
    out = planner.plan_once(planner.Params(), w, (250.0, 250.0), (5000.0, 5000.0), 100.0)
    assert not out.success and out.points_um == [] and "goal (5000, 5000) um lies outside the world" in out.reason


@settings(max_examples=200, deadline=None, derandomize=True, database=None)
@given(st.floats(allow_nan=True, allow_infinity=True))
def test_a_number_option_takes_exactly_the_finite_values_in_range(value: float) -> None:
    check = finite("--duration (seconds)", gt=0.0, le=100.0)
    allowed = math.isfinite(value) and 0.0 < value <= 100.0
    try:
        assert check(value) == value and allowed
    except typer.BadParameter as exc:
        assert not allowed and "--duration (seconds) must be a finite number > 0 and <= 100" in str(exc)


STUDY = """rig = "s"
[clock]
mode = "sim"
duration_s = 1.0
[world]
name = "maze-default"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 1
camera_fps = 0.0
[nodes.det]
plugin = "truth"
"""


@pytest.mark.parametrize("args, fragments", [
    (["sweep", "P", "--vary", "nodes.sim.params.watchdog_s=0:nan:1"], ["--vary", "must be finite numbers"]),
    (["sweep", "P", "--vary", "nodes.sim.params.watchdog_s=0:inf:1"], ["--vary", "must be finite numbers"]),
    (["sweep", "P", "--vary", "nodes.sim.params.watchdog_s=nan,1"],
     ["variant 'watchdog_s=nan'", "nodes.sim.params.watchdog_s' is nan"]),
    (["sweep", "P", "--vary", "nodes.sim.params.target_diameter_um=200,2900"],
     ["variant 'target_diameter_um=2900'", "no free place for a target"]),
    (["compare", "P", "B"], ["B: [world].start_um", "inside wall 0"]),
])
def test_studies_refuse_a_bad_variant_before_any_run(tmp_path: Path, args: list[str], fragments: list[str],
                                                     capsys: pytest.CaptureFixture[str],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "P").write_text(STUDY)
    (tmp_path / "B").write_text(STUDY.replace('name = "maze-default"', 'name = "maze-default"\nstart_um = [600, 600]'))
    out = cli_in_process([*args, "--out", str(tmp_path / "study")], tmp_path, capsys, monkeypatch)
    message = " ".join(out.stderr.split())
    assert out.returncode == 2, message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert "Traceback" not in message and not (tmp_path / "study").exists()


@pytest.mark.parametrize("record, fragment", [
    ("afile/run.mcap", "--record: the recording {tmp}/afile/run.mcap would lie under {tmp}/afile, which is a file"),
    ("adir", "--record: {tmp}/adir is a directory; give the recording's file name"),
])
def test_up_refuses_a_record_path_under_a_file_or_a_folder(tmp_path: Path, record: str, fragment: str, port: int,
                                                           capsys: pytest.CaptureFixture[str],
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "P").write_text(PROFILE)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    out = cli_in_process(["up", "P", "--record", str(tmp_path / record), "--port", str(port)], tmp_path, capsys,
                         monkeypatch)
    message = " ".join(out.stderr.split())
    assert out.returncode == 2 and fragment.format(tmp=tmp_path) in message, message
    assert list(tmp_path.iterdir()) and not (tmp_path / "adir.logs").exists()
