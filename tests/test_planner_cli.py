"""``swarmbus plan``: one query from the command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support.cli import swarmbus

from swarmbus.cli import plan as plan_cli
from swarmbus.contract.errors import SwarmbusError

WORLD = """size_um = [2000, 1200]
[[walls]]
rect = [600, 0, 700, 800]
[[walls]]
polygon = [[1300, 400], [1400, 400], [1400, 1200], [1300, 1200]]
"""


@pytest.fixture
def world(tmp_path: Path) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(WORLD)
    return path


@pytest.mark.parametrize("planner", ["orrt_star", "visgraph", "rrt_star"])
def test_plan_json(world: Path, planner: str) -> None:
    res = swarmbus("plan", "--world", str(world), "--start", "250,250", "--goal", "1750,250", "--planner", planner,
                   "--swarm-length-um", "100", "--param", "c_h=2", "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert {"success", "path", "length_um", "time_s", "min_clearance_um"} <= set(out)
    assert out["success"] and out["path"][0] == [250.0, 250.0] and out["path"][-1] == [1750.0, 250.0]
    assert out["min_clearance_um"] >= 100.0 - 1e-6 and out["length_um"] > 1500.0


def test_bad_parameter_names_the_key_and_the_bound(world: Path) -> None:
    with pytest.raises(SwarmbusError, match=r"params.K' is 0; it must be >= 1"):
        plan_cli.run_plan(str(world), "250,250", "1750,250", "orrt_star", 100.0, ["K=0"], 0)
    with pytest.raises(SwarmbusError, match="Did you mean"):
        plan_cli.run_plan(str(world), "250,250", "1750,250", "orrt_star", 100.0, ["KK=3"], 0)
    with pytest.raises(SwarmbusError, match="expected X,Y"):
        plan_cli.run_plan(str(world), "250", "1750,250", "visgraph", 100.0, [], 0)
    with pytest.raises(SwarmbusError, match="unknown planner"):
        plan_cli.run_plan(str(world), "250,250", "1750,250", "orrt", 100.0, [], 0)
