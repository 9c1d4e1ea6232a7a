"""The plugin contract: builtin and third-party plugins through one entry-point group, listed with params."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest
from conftest import pip_install
from support.cli import swarmbus

from swarmbus.record.mcap_file import read_recording

BUILTINS = {"simulator": "actuator", "coil": "actuator", "blob": "detector", "truth": "detector",
            "video": "camera", "orrt_star": "planner", "rrt_star": "planner", "ompl": "planner",
            "visgraph": "planner", "shortest_path": "selector", "sm": "controller", "pid": "controller",
            "mcap": "recorder"}


def test_plugins_json_lists_builtins_with_kind_distribution_and_params():
    out = swarmbus("plugins", "--json", check=True)
    listed = {p["name"]: p for p in json.loads(out.stdout)}
    for name, kind in BUILTINS.items():
        assert listed[name]["kind"] == kind
        assert listed[name]["distribution"] == "swarmbus"
    c_h = next(p for p in listed["orrt_star"]["params"] if p["name"] == "c_h")
    assert c_h["type"] == "float" and c_h["default"] == 1.75 and c_h["doc"]


@pytest.mark.slow
def test_third_party_distribution_runs_as_a_node(walker_dist, tmp_path, port):
    listed = {p["name"]: p for p in json.loads(swarmbus("plugins", "--json", check=True).stdout)}
    assert listed["walker"]["distribution"] == "swarmbus-walker" and listed["walker"]["version"] == "0.3.1"
    profile = tmp_path / "p.toml"
    profile.write_text(textwrap.dedent("""
        rig = "tp"
        seed = 5
        [clock]
        mode = "sim"
        [nodes.walk]
        plugin = "walker"
        [nodes.walk.params]
        step_um = 3.0
        [nodes.home]
        plugin = "homing"
    """))
    swarmbus("up", str(profile), "--duration", "2", "--record", str(tmp_path / "r.mcap"), "--port", str(port),
            check=True)
    rec = read_recording(tmp_path / "r.mcap")
    assert not rec.truncated
    assert len(rec.topic("swarm")) == 20 and len(rec.topic("command")) == 20
    assert rec.metadata["plugins"]["walker"] == "swarmbus-walker 0.3.1"
    cmd = rec.topic("command")[0].data
    assert cmd["source"] == "home" and cmd["parents"] == ["walk/1"]


@pytest.mark.slow  # builds and installs a distribution
def test_a_misspelled_hook_is_refused(tmp_path: Path):
    src = tmp_path / "typo"
    (src / "swarmbus_typo").mkdir(parents=True)
    (src / "pyproject.toml").write_text(textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=61"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "swarmbus-typo"
        version = "0.0.1"
        [project.entry-points.swarmbus]
        typo = "swarmbus_typo"
        [tool.setuptools]
        packages = ["swarmbus_typo"]
    """))
    (src / "swarmbus_typo" / "__init__.py").write_text(textwrap.dedent("""
        from swarmbus.contract.hookspecs import hookimpl

        @hookimpl
        def register_plugin(register):
            pass
    """))
    out = swarmbus("plugins", extra_path=pip_install(src, tmp_path / "build"))
    assert out.returncode == 2
    message = " ".join(out.stderr.split())
    assert "register_plugin" in message and "register_plugins" in message and "swarmbus_typo" in message
    assert "Traceback" not in out.stderr
