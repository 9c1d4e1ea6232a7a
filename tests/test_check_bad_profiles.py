"""``swarmbus check`` catches what ``swarmbus up`` would reject: one table of bad profiles, each refused by
``check`` with exit code 2 and a one-paragraph message naming the file and the key, and by ``up`` in the same
way before anything starts (no traceback, no node process left behind)."""

from __future__ import annotations

import os
import subprocess
import textwrap
import uuid
from pathlib import Path

import pytest
from conftest import SWARMBUS, run_cli
from support.inprocess import cli_in_process

BASE = """
rig = "t"
[clock]
mode = "sim"
duration_s = 1.0
[world]
name = "open"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 1
camera_fps = 0.0
[nodes.det]
plugin = "truth"
"""

WORLD = "size_um = [1000, 1000]\n{}[[walls]]\nrect = [100, 100, 300, 300]\n"


def world_profile(world_text: str) -> dict[str, str]:
    """A profile whose world is a TOML file beside it."""
    return {"world.toml": world_text,
            "bad.toml": BASE.replace('name = "open"', 'file = "world.toml"')}


def extend(text: str) -> dict[str, str]:
    """A profile that extends BASE with ``text``."""
    return {"base.toml": BASE, "bad.toml": 'extends = "base.toml"\n' + textwrap.dedent(text)}


#: (case id, files, fragments the message must hold besides the profile's path)
CASES = [
    ("rate_hz inf", extend("[nodes.det]\nrate_hz = inf\n"), ["nodes.det.rate_hz", "not inf", "finite"]),
    ("rate_hz nan", extend("[nodes.det]\nrate_hz = nan\n"), ["nodes.det.rate_hz", "not nan"]),
    ("step_s inf", extend("[clock]\nstep_s = inf\n"), ["clock.step_s", "not inf", "finite"]),
    ("node_timeout_s nan", extend("[clock]\nnode_timeout_s = nan\n"), ["clock.node_timeout_s", "not nan"]),
    ("duration_s inf", extend("[clock]\nduration_s = inf\n"), ["clock.duration_s", "not inf"]),
    ("latency_s inf", extend("[nodes.det]\nlatency_s = inf\n"), ["nodes.det.latency_s", "whole number of clock"]),
    ("rig empty", extend('rig = ""\n'), ["key 'rig' is ''", "single Zenoh key chunk"]),
    ("rig wildcard", extend('rig = "a/b/**"\n'), ["key 'rig' is 'a/b/**'", "single Zenoh key chunk", "no '/', '*'"]),
    ("rig verbatim", extend('rig = "@sys"\n'), ["key 'rig' is '@sys'", "letters, digits"]),
    ("node name wildcard", extend('[nodes."a*"]\nplugin = "truth"\n'), ["nodes.a*", "node name"]),
    ("host name slash", extend('[nodes.det]\nhost = "pc/1"\n'), ["nodes.det.host", "host name"]),
    ("node named recorder", extend('[nodes.recorder]\nplugin = "truth"\n'), ["nodes.recorder", "reserved"]),
    ("seed negative", extend("seed = -1\n"), ["key 'seed' is -1", ">= 0"]),
    ("max_restarts text", extend('[policy]\nmax_restarts = "x"\n'), ["policy.max_restarts"]),
    ("backoff_s nan", extend("[policy]\nbackoff_s = nan\n"), ["policy.backoff_s", "not nan"]),
    ("wall outside the world", world_profile("size_um = [1000, 1000]\n[[walls]]\nrect = [2000, 2000, 3000, 3000]\n"),
     ["[world].file", "walls[0].rect", "outside the world", "0..1000 x 0..1000"]),
    ("wall partly outside", world_profile("size_um = [1000, 1000]\n[[walls]]\npolygon = [[900, 0], [1100, 0], "
                                          "[1000, 100]]\n"), ["walls[0].polygon", "outside the world"]),
    ("zero-width rect", world_profile("size_um = [1000, 1000]\n[[walls]]\nrect = [100, 100, 100, 300]\n"),
     ["walls[0].rect", "zero width"]),
    ("nan wall", world_profile("size_um = [1000, 1000]\n[[walls]]\nrect = [100, 100, nan, 300]\n"),
     ["walls[0].rect", "finite"]),
    ("nan polygon vertex", world_profile("size_um = [1000, 1000]\n[[walls]]\npolygon = [[1, 1], [nan, 5], "
                                         "[5, 9]]\n"), ["walls[0].polygon", "finite"]),
    ("infinite world", world_profile("size_um = [inf, 1000]\n"), ["size_um", "is [inf, 1000]", "finite"]),
    ("nan target", world_profile(WORLD.format("targets_um = [[nan, 5]]\n")), ["targets_um[0]", "finite"]),
    ("um_per_px text", {"m.png": "", "bad.toml": BASE.replace('name = "open"', 'image = "m.png"\num_per_px = "five"')},
     ["[world].um_per_px", "'five'", "positive finite number"]),
    ("threshold text", {"m.png": "", "bad.toml": BASE.replace('name = "open"', 'image = "m.png"\num_per_px = 5.0\n'
                                                                             'threshold = "half"')},
     ["[world].threshold", "0 to 255"]),
    ("world key after walls", world_profile(WORLD.format("") + "start_um = [500, 500]\n"),
     ["walls[0]", "It also holds start_um"]),
    ("world key misspelt", world_profile(WORLD.format("start = [500, 500]\n")), ["key 'start'", "not a world key"]),
    ("world file a folder", {"w.toml/x": "", "bad.toml": BASE.replace('name = "open"', 'file = "w.toml"')},
     ["[world].file", "is a directory"]),
    ("world start in a wall", world_profile(WORLD.format("start_um = [200, 200]\n")),
     ["start_um", "inside wall 0", "free space"]),
    ("profile start in a wall", {"world.toml": WORLD.format(""),
                                 "bad.toml": BASE.replace('name = "open"', 'file = "world.toml"\nstart_um = [150, 250]')},
     ["[world].start_um", "inside wall 0"]),
    ("start outside the world", extend("[world]\nstart_um = [-5, 10]\n"), ["[world].start_um", "outside the world"]),
    ("simulator start in a wall", {"world.toml": WORLD.format(""), "bad.toml": BASE.replace('name = "open"', 'file = "world.toml"')
                                   .replace("n_targets = 1", "n_targets = 1\nstart_um = [200, 200]")},
     ["nodes.sim.params", "start_um is [200, 200], inside wall 0"]),
    ("no room for the targets", extend("[world]\nname = \"open\"\n[nodes.sim.params]\nn_targets = 3\n"
                                       "target_diameter_um = 2500.0\n"),
     ["nodes.sim.params", "no free place for a target"]),
    ("raster too large", world_profile("size_um = [100000, 100000]\n"), ["nodes.sim.params", "physics_um_per_px"]),
    ("record under a file", {"afile": "x", "bad.toml": 'extends = "base.toml"\n[record]\npath = "afile/run.mcap"\n',
                             "base.toml": BASE}, ["record.path", "afile", "which is a file"]),
    ("record is a folder", {"adir/keep": "", "bad.toml": 'extends = "base.toml"\n[record]\npath = "adir"\n',
                            "base.toml": BASE}, ["record.path", "adir is a directory"]),
    ("record template", extend('[record]\npath = "runs/{experiment}.mcap"\n'),
     ["record.path", "not a valid template", "{rig}, {time}, {seed}, {host}"]),
    ("record compression", extend('[record]\ncompression = "zip"\n'), ["record.compression", "allowed"]),
    ("record plugin", extend('[record]\nplugin = "truth"\n'), ["record.plugin", "installed recorder plugins: mcap"]),
    ("coil max_current_A nan", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\n'
                                      'max_current_A = [nan, nan, nan]\n'),
     ["nodes.coil.params.max_current_A", "item [0] is nan", "not a finite number"]),
    ("coil max_current_A inf", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\n'
                                      'max_current_A = [8.0, inf, 8.0]\n'),
     ["nodes.coil.params.max_current_A", "item [1] is inf"]),
    ("coil max_current_A negative", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\n'
                                           'max_current_A = [8.0, -1.0, 8.0]\n'),
     ["nodes.coil.params.max_current_A", "item [1] is -1.0", ">= 0"]),
    ("coil max_slew_A_s nan", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\n'
                                     'max_slew_A_s = [nan, 1.0, 1.0]\n'),
     ["nodes.coil.params.max_slew_A_s", "not a finite number"]),
    ("coil max_slew_A_s scalar nan", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\n'
                                            'max_slew_A_s = nan\n'),
     ["nodes.coil.params.max_slew_A_s", "Expected `array`"]),
    ("coil mT per A zero", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\n'
                                  'coil_mT_per_A = [2.0, 0.0, 2.0]\n'),
     ["nodes.coil.params", "coil_mT_per_A must be three finite positive numbers", "[2.0, 0.0, 2.0]"]),
    ("coil field_mT nan", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\nfield_mT = nan\n'),
     ["nodes.coil.params.field_mT", "is nan, not a finite number", ">= 0"]),
    ("coil watchdog_s nan", extend('[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\nwatchdog_s = nan\n'),
     ["nodes.coil.params.watchdog_s", "is nan"]),
    ("simulator watchdog_s inf", extend("[nodes.sim.params]\nwatchdog_s = inf\n"),
     ["nodes.sim.params.watchdog_s", "is inf"]),
    ("planner c_h nan", extend('[nodes.planner]\nplugin = "orrt_star"\n[nodes.planner.params]\nc_h = nan\n'),
     ["nodes.planner.params.c_h", "is nan", ">= 0"]),
    ("video source missing", extend('[nodes.cam]\nplugin = "video"\n[nodes.cam.params]\nsource = "nope.mp4"\n'),
     ["nodes.cam.params", "source 'nope.mp4' is neither a device index nor an existing video file"]),
    ("fixed path of one point", extend('[nodes.path]\nplugin = "fixed_path"\n[nodes.path.params]\nshape = "points"\n'
                                       'points_um = [[1.0, 2.0]]\n'), ["nodes.path.params", "at least two"]),
    ("blob reference unreadable", extend('[nodes.blob]\nplugin = "blob"\n[nodes.blob.params]\nwalls = "reference"\n'
                                         'reference_image = "none.png"\n'),
     ["nodes.blob.params", "reference_image 'none.png' is not a readable image"]),
    ("zenoh without loopback", extend('[zenoh]\nlisten = {endpoints = ["tcp/0.0.0.0:7999"]}\n'),
     ["tcp/127.0.0.1", "listen.endpoints"]),
    ("extends a binary file", {"b.toml": "\udcff", "bad.toml": 'extends = "b.toml"\n'}, ["b.toml", "not a text file"]),
]


def write_case(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text.encode("utf-8", "surrogateescape"))
    return tmp_path / "bad.toml"


def paragraph(stderr: str) -> str:
    return " ".join(stderr.split())


def assert_refused(out: subprocess.CompletedProcess[str], profile: Path, fragments: list[str]) -> None:
    message = paragraph(out.stderr)
    assert out.returncode == 2, (out.returncode, message)
    assert str(profile.name) in message, message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert "Traceback" not in out.stderr and "unexpected" not in message, message
    assert message.count("error:") == 1, message


@pytest.mark.parametrize("files, fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_check_refuses_in_one_paragraph(tmp_path: Path, files: dict[str, str], fragments: list[str],
                                        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    profile = write_case(tmp_path, files)
    assert_refused(cli_in_process(["check", str(profile)], tmp_path, capsys, monkeypatch), profile, fragments)


def test_check_refuses_as_a_command_too(tmp_path: Path) -> None:
    profile = write_case(tmp_path, extend('rig = "a/b/**"\n'))
    assert_refused(run_cli("check", str(profile), cwd=tmp_path), profile, ["key 'rig'", "single Zenoh key chunk"])


def child_processes() -> set[int]:
    """Processes whose parent is this test process (a node `up` started would be one)."""
    me, found = str(os.getpid()), set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[1] == me:
                found.add(int(entry.name))
    return found


@pytest.mark.parametrize("files, fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_up_refuses_the_same_way_and_starts_nothing(tmp_path: Path, files: dict[str, str], fragments: list[str],
                                                    port: int, capsys: pytest.CaptureFixture[str],
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    profile = write_case(tmp_path, files)
    # --port replaces the loopback endpoint, which would repair the case without one
    ports = [] if "tcp/0.0.0.0:7999" in files.get("bad.toml", "") else ["--port", str(port)]
    before = child_processes()
    out = cli_in_process(["up", str(profile), "--duration", "1", *ports], tmp_path, capsys, monkeypatch)
    assert_refused(out, profile, fragments)
    assert child_processes() - before == set()
    assert not (tmp_path / "runs").exists(), "up wrote a run folder although it refused the profile"


#: Cases that `up` used to fail only after starting node processes (a recorder, a simulator).
STARTED_NODES_BEFORE = ["rig wildcard", "record is a folder", "wall outside the world", "simulator start in a wall"]


@pytest.mark.parametrize("case", STARTED_NODES_BEFORE)
def test_up_as_a_command_leaves_no_process(tmp_path: Path, case: str, port: int) -> None:
    files, fragments = next(c[1:] for c in CASES if c[0] == case)
    profile = write_case(tmp_path, files)
    tag = uuid.uuid4().hex
    env = {**os.environ, "COLUMNS": "200", "SWARMBUS_TEST_TAG": tag}
    out = subprocess.run([SWARMBUS, "up", str(profile), "--duration", "1", "--port", str(port)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120, env=env)
    assert_refused(out, profile, fragments)
    assert node_processes_tagged(f"SWARMBUS_TEST_TAG={tag}") == []


def node_processes_tagged(tag: str) -> list[int]:
    """Processes whose environment carries ``tag`` (everything `up` starts inherits its environment)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if tag.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def test_check_names_file_node_key_and_allowed_range() -> None:
    """The table above covers every case the issue lists; this keeps the list honest."""
    ids = {c[0] for c in CASES}
    for listed in ("rate_hz inf", "step_s inf", "rig empty", "rig wildcard", "wall outside the world",
                   "zero-width rect", "nan wall", "infinite world", "um_per_px text", "record under a file",
                   "record is a folder", "world start in a wall", "coil max_current_A nan", "coil max_slew_A_s nan",
                   "coil field_mT nan", "coil watchdog_s nan", "planner c_h nan"):
        assert listed in ids
