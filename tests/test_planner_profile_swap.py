"""Swapping a node's plugin in a child profile drops the parent's params for the old plugin."""

from __future__ import annotations

from pathlib import Path

from conftest import run_cli

from swarmbus.config.profile import deep_merge

DEMO = Path(__file__).resolve().parents[1] / "profiles" / "demo.toml"


def test_a_child_profile_swaps_the_planner_over_demo(walker_dist, tmp_path: Path) -> None:
    child = tmp_path / "grid.toml"
    child.write_text(f'extends = "{DEMO}"\n\n[nodes.planner]\nplugin = "gridplan"\n')
    res = run_cli("check", str(child))
    assert res.returncode == 0, res.stdout + res.stderr  # no "unknown parameter c_h of plugin gridplan"
    tuned = tmp_path / "grid-tuned.toml"
    tuned.write_text(f'extends = "{DEMO}"\n\n[nodes.planner]\nplugin = "gridplan"\n\n[nodes.planner.params]\n'
                     f'cell_um = 40.0\nc_h = 2.0\n')
    assert run_cli("check", str(tuned)).returncode == 0
    wrong = tmp_path / "grid-wrong.toml"
    wrong.write_text(f'extends = "{DEMO}"\n\n[nodes.planner]\nplugin = "gridplan"\n\n[nodes.planner.params]\nK = 5\n')
    bad = run_cli("check", str(wrong))
    assert bad.returncode != 0 and "K" in bad.stderr and "Traceback" not in bad.stderr


def test_the_merge_keeps_params_when_the_plugin_stays() -> None:
    base = {"nodes": {"planner": {"plugin": "orrt_star", "rate_hz": 2.0, "params": {"c_h": 1.75, "K": 300}},
                      "selector": {"plugin": "shortest_path"}}}
    same = deep_merge(base, {"nodes": {"planner": {"plugin": "orrt_star", "params": {"K": 500}}}})
    assert same["nodes"]["planner"]["params"] == {"c_h": 1.75, "K": 500}
    swapped = deep_merge(base, {"nodes": {"planner": {"plugin": "rrt_star"}}})
    assert swapped["nodes"]["planner"] == {"plugin": "rrt_star", "rate_hz": 2.0}
    assert swapped["nodes"]["selector"] == {"plugin": "shortest_path"}
    untouched = deep_merge(base, {"nodes": {"planner": {"rate_hz": 4.0}}})
    assert untouched["nodes"]["planner"]["params"] == {"c_h": 1.75, "K": 300}
    shared = {"nodes": {"controller": {"params": {"lambda_um": 5.0}}}}  # no plugin named: shared params
    picked = deep_merge(shared, {"nodes": {"controller": {"plugin": "sm", "params": {"k": 3.0}}}})
    assert picked["nodes"]["controller"] == {"plugin": "sm", "params": {"lambda_um": 5.0, "k": 3.0}}
