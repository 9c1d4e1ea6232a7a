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


def test_moving_targets_replan_warm_and_report_cold_and_warm(tmp_path: Path) -> None:
    world = tmp_path / "s.toml"
    world.write_text(WORLD)
    replans = bench.bench_moving([str(world)], seeds=1, queries=1, cycles=4, targets=2, swarm_length_um=120.0,
                                 params={"K": 60})
    assert len(replans) == 8 and [r.cycle for r in replans] == [0, 0, 1, 1, 2, 2, 3, 3]
    assert {r.mode for r in replans if r.cycle == 0} == {"cold"}
    assert {r.mode for r in replans if r.cycle == 1} == {"warm"}  # small moves: the previous route still fits
    # then each new target's route gets one fresh second opinion, one target per cycle
    assert [sum(r.mode == "cold" for r in replans if r.cycle == c) for c in (2, 3)] == [1, 1]
    assert all(r.solved and not r.violation and r.ratio <= 1.02 for r in replans)
    rows = {r["mode"]: r for r in bench.summarize_moving(replans)}
    assert rows["cold"]["plans"] == 4 and rows["warm"]["plans"] == 4 and rows["all"]["plans"] == 8
    paths = bench.save_moving(replans, tmp_path / "out")
    assert len(paths["runs"].read_text().splitlines()) == 9
