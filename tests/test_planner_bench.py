"""The planner benchmark on a small maze: every figure present, the yardstick exact, the plot written."""

from __future__ import annotations

import json
import math
from pathlib import Path

from swarmbus_plugins.planners import bench
from swarmbus_plugins.planners.plugins import ORRTStar, RRTStar, VisGraph

WORLD = """size_um = [2000, 1200]
start_um = [250, 250]
[[walls]]
rect = [600, 0, 700, 800]
[[walls]]
rect = [1300, 400, 1400, 1200]
"""


def test_bench_runs_summarises_and_saves(tmp_path: Path) -> None:
    world = tmp_path / "s.toml"
    world.write_text(WORLD)
    configs = [bench.Config("orrt_star", ORRTStar, {"c_h": 1.75, "K": 50}, "K=50"),
               bench.Config("orrt_star", ORRTStar, {"c_h": 1.75, "K": 50}, "K=300", mode="warm"),
               bench.Config("rrt_star", RRTStar, {"c_h": 1.75, "iterations": 300}, "300it"),
               bench.Config("visgraph", VisGraph, {"c_h": 1.75}, "exact")]
    seen = []
    runs = bench.bench_planners([str(world)], seeds=1, queries=2, swarm_length_um=120.0, configs=configs,
                                progress=lambda done, total, label: seen.append((done, total)))
    assert seen[-1][0] == seen[-1][1] == len(runs) == 8
    exact = [r for r in runs if r.planner == "visgraph"]
    assert all(r.solved and math.isclose(r.ratio, 1.0) for r in exact)
    orrt = [r for r in runs if r.planner == "orrt_star"]
    assert all(r.solved and not r.violation and r.ratio <= 1.02 for r in orrt)
    rows = {(r["planner"], r["mode"]): r for r in bench.summarize(runs)}
    assert rows[("orrt_star", "cold")]["solved"] == 1.0 and rows[("orrt_star", "cold")]["violations"] == 0
    paths = bench.save(runs, tmp_path / "out")
    assert paths["plot"].stat().st_size > 1000
    summary = json.loads(paths["summary"].read_text())
    assert {"summary", "eta"} <= set(summary)
    assert len(paths["runs"].read_text().splitlines()) == len(runs) + 1
