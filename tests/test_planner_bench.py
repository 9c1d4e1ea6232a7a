"""ORRT* replanning against moving targets: warm (from the previous path) when asked, cold by default."""

from __future__ import annotations

from pathlib import Path

from swarmbus_plugins.planners import bench

WORLD = """size_um = [2000, 1200]
start_um = [250, 250]
[[walls]]
rect = [600, 0, 700, 800]
[[walls]]
rect = [1300, 400, 1400, 1200]
"""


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


def test_moving_targets_plan_cold_every_cycle_without_warm_start(tmp_path: Path) -> None:
    world = tmp_path / "s.toml"
    world.write_text(WORLD)
    replans = bench.bench_moving([str(world)], seeds=1, queries=1, cycles=3, targets=2, swarm_length_um=120.0,
                                 params={"K": 60, "reuse_previous": False})
    assert len(replans) == 6 and {r.mode for r in replans} == {"cold"}
    assert all(r.solved and not r.violation and r.ratio <= 1.02 for r in replans)
    assert bench.summarize_moving(replans)[0]["rate_hz"] > 0
