"""``swarmbus check`` and ``swarmbus up`` warn, naming them, about two publishers of one topic, inputs nobody
publishes and a swarm start the simulator has to move; a profile with warnings still passes."""

from __future__ import annotations

import textwrap
from pathlib import Path

from conftest import run_cli

from swarmbus.config.checks import check_profile, topic_warnings
from swarmbus.config.profile import load_profile

BASE = """
rig = "warn"
[clock]
mode = "sim"
duration_s = 0.3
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


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(textwrap.dedent(text))
    return path


def test_two_publishers_of_one_topic_are_named(tmp_path: Path) -> None:
    prof = load_profile(write(tmp_path, BASE + '[nodes.det2]\nplugin = "truth"\n'))
    warnings = topic_warnings(prof)
    swarm = [w for w in warnings if "topic 'swarm' has 2 publishers" in w]
    assert len(swarm) == 1 and "det (truth)" in swarm[0] and "det2 (truth)" in swarm[0]


def test_an_input_nobody_publishes_is_named(tmp_path: Path) -> None:
    prof = load_profile(write(tmp_path, BASE))
    assert topic_warnings(prof) == [f"{prof.path}: node sim (simulator) reads 'command', which no node of the "
                                    f"profile publishes, so it never receives one."]


def test_a_complete_profile_has_no_topic_warning(tmp_path: Path) -> None:
    prof = load_profile(write(tmp_path, BASE + '[nodes.pl]\nplugin = "visgraph"\n[nodes.sel]\nplugin = '
                                              '"shortest_path"\n[nodes.ctl]\nplugin = "sm"\n'))
    assert topic_warnings(prof) == []


def test_a_disabled_node_neither_publishes_nor_reads(tmp_path: Path) -> None:
    prof = load_profile(write(tmp_path, BASE + '[nodes.det2]\nplugin = "truth"\nenabled = false\n'))
    assert not any("publishers" in w for w in topic_warnings(prof))


def test_a_start_the_simulator_moves_is_a_warning_with_the_new_place(tmp_path: Path) -> None:
    prof = load_profile(write(tmp_path, BASE.replace('name = "open"', 'name = "maze-default"\nstart_um = [1, 1]')))
    notes = check_profile(prof).warnings
    moved = [w for w in notes if "nodes.sim (simulator)" in w]
    assert len(moved) == 1 and "(1, 1) um is closer than the contact radius 100 um" in moved[0]
    assert "(101, 101) um" in moved[0]


def test_check_prints_the_warnings_and_passes(tmp_path: Path) -> None:
    out = run_cli("check", str(write(tmp_path, BASE + '[nodes.det2]\nplugin = "truth"\n')))
    text = " ".join(out.stderr.split())
    assert out.returncode == 0, text
    assert "warning: " in text and "topic 'swarm' has 2 publishers: det (truth), det2 (truth)" in text
    assert "node sim (simulator) reads 'command'" in text and out.stdout.startswith("ok:")


def test_up_prints_the_same_warnings(tmp_path: Path, port: int) -> None:
    profile = write(tmp_path, BASE + '[nodes.det2]\nplugin = "truth"\n[record]\nenabled = false\n')
    out = run_cli("up", str(profile), "--port", str(port), cwd=tmp_path)
    text = " ".join(out.stderr.split())
    assert out.returncode == 0, text
    assert "warning: " in text and "topic 'swarm' has 2 publishers: det (truth), det2 (truth)" in text
    assert text.index("warning:") < text.index("run ended")


def test_an_existing_recording_is_named_before_it_is_replaced(tmp_path: Path) -> None:
    (tmp_path / "old.mcap").write_bytes(b"x")
    prof = load_profile(write(tmp_path, BASE + '[nodes.pl]\nplugin = "visgraph"\n[nodes.sel]\nplugin = '
                                              '"shortest_path"\n[nodes.ctl]\nplugin = "sm"\n'))
    notes = check_profile(prof, record=tmp_path / "old.mcap").warnings
    assert notes == [f"--record: {tmp_path / 'old.mcap'} exists and the run replaces it; give another path to keep it."]


def test_a_child_that_names_another_world_replaces_the_base_world(tmp_path: Path) -> None:
    base = tmp_path / "base.toml"
    base.write_text(BASE.replace('name = "open"', 'name = "maze-default"\nstart_um = [300, 300]'))
    (tmp_path / "w.toml").write_text("size_um = [1500, 1500]\n")
    child = tmp_path / "child.toml"
    child.write_text('extends = "base.toml"\n[world]\nfile = "w.toml"\n')
    prof = load_profile(child)
    assert prof.data["world"] == {"file": "w.toml"}
    world = prof.world()
    assert world.size_um == (1500.0, 1500.0) and world.start_um is None
    other = tmp_path / "start.toml"
    other.write_text('extends = "base.toml"\n[world]\nstart_um = [900, 300]\n')
    assert load_profile(other).world().start_um == (900.0, 300.0)  # a table without a source still merges


def test_a_child_that_only_moves_the_start_keeps_the_base_world_file(tmp_path: Path) -> None:
    (tmp_path / "base").mkdir()
    (tmp_path / "base" / "w.toml").write_text("size_um = [1500, 1500]\n")
    (tmp_path / "base" / "base.toml").write_text(BASE.replace('name = "open"', 'file = "w.toml"'))
    child = tmp_path / "child.toml"
    child.write_text('extends = "base/base.toml"\n[world]\nstart_um = [900, 300]\n')
    world = load_profile(child).world()
    assert world.size_um == (1500.0, 1500.0) and world.start_um == (900.0, 300.0)
