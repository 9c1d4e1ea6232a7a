"""Profiles: extends with deep merge, and one-paragraph errors naming the file, the key and what is allowed."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from support.cli import swarmbus

from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError

BASE = """
rig = "t"
[clock]
mode = "sim"
[world]
name = "open"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 2
camera_fps = 10.0
[nodes.det]
plugin = "truth"
"""


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def test_extends_deep_merges_relative_to_the_naming_file(tmp_path):
    (tmp_path / "base").mkdir()
    write(tmp_path / "base" / "base.toml", BASE)
    child = write(tmp_path / "child.toml", """
        extends = "base/base.toml"
        [nodes.sim.params]
        n_targets = 3
    """)
    prof = load_profile(child)
    assert prof.data["nodes"]["sim"]["params"] == {"n_targets": 3, "camera_fps": 10.0}
    assert set(prof.nodes) == {"sim", "det"} and prof.clock["mode"] == "sim"


def test_extends_cycle_is_refused(tmp_path):
    write(tmp_path / "a.toml", 'extends = "b.toml"\n')
    write(tmp_path / "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(SwarmbusError, match="cycle"):
        load_profile(tmp_path / "a.toml")


@pytest.mark.parametrize("text, expected", [
    ("rig = \n", ["not valid TOML", "line 1"]),
    (BASE.replace('plugin = "truth"', 'plugin = "truht"'),
     ["nodes.det.plugin", 'unknown plugin "truht"', 'Did you mean "truth"', "Known plugins:", "orrt_star"]),
    (BASE.replace("n_targets = 2", "n_target = 2"),
     ["nodes.sim.params.n_target", 'Did you mean "n_targets"', "Known parameters of plugin 'simulator':"]),
    (BASE.replace("n_targets = 2", 'n_targets = "two"'),
     ["nodes.sim.params.n_targets", "Expected `int`, got `str`"]),
    (BASE.replace('mode = "sim"', 'mode = "fast"'), ["clock.mode", "'wall'", "'sim'"]),
    (BASE.replace('plugin = "truth"', 'plugin = "truth"\nnice = 30'), ["nodes.det.nice", "from -20 to 19"]),
    (BASE + "\n[polcy]\non_crash = 'stop'\n", ["unknown key 'polcy'", 'Did you mean "policy"']),
    (BASE.replace('name = "open"', 'name = "mazee-default"'), ['unknown world "mazee-default"', "maze-default"]),
])
def test_check_reports_bad_input_in_one_paragraph(tmp_path, text, expected):
    profile = write(tmp_path / "bad.toml", text)
    out = swarmbus("check", str(profile))
    assert out.returncode == 2
    message = " ".join(out.stderr.split())
    assert str(profile) in message
    for fragment in expected:
        assert fragment in message, (fragment, message)
    assert "Traceback" not in out.stderr


def test_missing_profile_file_is_named(tmp_path):
    out = swarmbus("up", str(tmp_path / "nope.toml"))
    assert out.returncode == 2 and "nope.toml: profile file not found" in " ".join(out.stderr.split())


def test_debug_shows_the_traceback(tmp_path):
    out = swarmbus("--debug", "check", str(write(tmp_path / "bad.toml", "rig = \n")))
    assert out.returncode == 2 and "Traceback" in out.stderr


def test_check_accepts_a_good_profile_and_says_so_on_stdout(tmp_path):
    good = write(tmp_path / "good.toml", BASE)
    out = swarmbus("check", str(good))
    # Results on stdout; stderr holds warnings only (this profile has no controller, which check names).
    assert out.returncode == 0 and all(line.startswith("warning: ") for line in out.stderr.splitlines()
                                       if not line.startswith(" ")), out.stderr
    assert "reads 'command', which no node of the profile publishes" in " ".join(out.stderr.split())
    assert " ".join(out.stdout.split()) == (f"ok: {good} — rig t, clock sim, nodes sim (simulator), det (truth); "
                                            f"world open 3000 x 3000 um.")
    data = json.loads(swarmbus("check", str(good), "--json", check=True).stdout)
    assert data["ok"] is True and data["rig"] == "t" and data["clock"] == "sim"
    assert [(n["name"], n["plugin"]) for n in data["nodes"]] == [("sim", "simulator"), ("det", "truth")]
    assert data["world"]["name"] == "open"


def test_usage_errors_name_the_problem_and_exit_2():
    out = swarmbus("up")
    assert out.returncode == 2 and "Missing argument 'profile'" in out.stderr and "Traceback" not in out.stderr
    out = swarmbus("frobnicate")
    assert out.returncode == 2 and "No such command 'frobnicate'" in out.stderr
