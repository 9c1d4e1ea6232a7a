"""A third-party planner (the fixture distribution's ``gridplan``) in ``swarmbus plan`` and ``swarmbus bench
planners``, and the bench's OMPL logs read back by OMPL's own ``ompl_benchmark_statistics``."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

from conftest import run_cli

WORLD = """size_um = [2000, 1200]
[[walls]]
rect = [600, 0, 700, 800]
[[walls]]
rect = [1300, 400, 1400, 1200]
"""


def test_third_party_planner_plans_through_the_cli(walker_dist, tmp_path: Path) -> None:
    world = tmp_path / "s.toml"
    world.write_text(WORLD)
    res = run_cli("plan", "--world", str(world), "--start", "250,250", "--goal", "1750,250", "--planner", "gridplan",
                  "--swarm-length-um", "100", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["success"] and out["planner"] == "gridplan"
    assert out["path"][0] == [250.0, 250.0] and out["path"][-1] == [1750.0, 250.0]
    # it must go over the first wall (top at 800 um) and under the second (bottom at 400 um), keeping 87.5 um
    assert out["min_clearance_um"] >= 87.5 - 1e-6
    assert max(p[1] for p in out["path"]) >= 800 + 87.5 - 1e-6
    listed = run_cli("plugins", "--json")
    assert listed.returncode == 0 and "gridplan" in listed.stdout


def test_third_party_planner_in_the_bench_and_the_ompl_round_trip(walker_dist, tmp_path: Path) -> None:
    out = tmp_path / "bench"
    res = run_cli("bench", "planners", "--planner", "gridplan", "--planner", "gridplan:cell_um=50",
                  "--planner", "visgraph", "--worlds", "gen:rooms:1", "--queries", "2", "--seeds", "1",
                  "--out", str(out), "--database", str(tmp_path / "direct.db"), timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    summary = json.loads((out / "summary.json").read_text())
    rows = {(r["family"], r["planner"]): r for r in summary["summary"]}
    grid = rows[("rooms", "gridplan")]
    assert grid["runs"] == 2 and grid["success"] == 1.0 and grid["buffer_kept"] == 1.0
    assert 1.0 <= grid["ratio_median"] <= 1.15  # a grid path with shortcuts: near, never below the optimum
    assert rows[("rooms", "visgraph")]["ratio_worst"] == 1.0
    # OMPL's own script reads the logs into the database Planner Arena opens
    db = tmp_path / "planners.db"
    script = Path(sys.executable).with_name("ompl_benchmark_statistics")
    subprocess.run([str(script), "-d", str(db), *map(str, sorted((out / "ompl").glob("*.log")))], check=True,
                   capture_output=True, timeout=120)
    con = sqlite3.connect(db)
    planners = dict(con.execute("SELECT id, name FROM plannerConfigs"))
    assert sorted(planners.values()) == ["geometric_gridplan", "geometric_gridplan:cell_um=50", "geometric_visgraph"]
    (family,) = con.execute("SELECT family FROM experiments").fetchone()
    assert family == "rooms"
    rows_db = con.execute("SELECT plannerid, solved, length, time, graph_states, ratio_to_optimum, "
                          "correct_solution, status FROM runs").fetchall()
    assert len(rows_db) == 6
    assert all(solved == 1 and correct == 1 and status == 0 and length > 0 and t > 0 and states > 0
               for _, solved, length, t, states, _, correct, status in rows_db)
    ratios = {planners[row[0]]: row[5] for row in rows_db}
    assert ratios["geometric_visgraph"] == 1.0
    views = {name for (name,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'view'")}
    assert "bestPlannerConfigs" in views
    direct = sqlite3.connect(tmp_path / "direct.db")  # --database does the same through ompl.tools
    assert direct.execute("SELECT COUNT(*) FROM runs").fetchone() == (6,)
