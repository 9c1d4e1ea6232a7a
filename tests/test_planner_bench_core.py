"""The core planner bench: planner specs, world specs, judging against the optimum, and eta."""

from __future__ import annotations

import math

import pytest

from swarmbus.analysis import planner_bench as pb
from swarmbus.contract.errors import SwarmbusError


def test_planner_specs() -> None:
    assert pb.parse_planner("ompl:BITstar").params == {"planner": "BITstar"}
    spec = pb.parse_planner("rrt_star:c_h=0,time_budget_s=0.25,simplify=reduce")
    assert spec.name == "rrt_star" and spec.params == {"c_h": 0, "time_budget_s": 0.25, "simplify": "reduce"}
    with pytest.raises(SwarmbusError, match="Did you mean"):
        pb.build_planner(pb.parse_planner("orrt"), 1.75)
    with pytest.raises(SwarmbusError, match="unknown parameter"):
        pb.build_planner(pb.parse_planner("visgraph:K=3"), 1.75)


def test_world_specs() -> None:
    cases = pb.resolve_worlds(["builtin", "gen:spiral:7"])
    assert [c.family for c in cases] == ["builtin"] * 3 + ["spiral"]
    assert cases[-1].load().name == "gen-spiral-7"
    with pytest.raises(SwarmbusError, match="gen:KIND:SEED"):
        pb.resolve_worlds(["gen:spiral"])
    with pytest.raises(SwarmbusError, match="Did you mean"):
        pb.resolve_worlds(["gen:spirl:1"])
    with pytest.raises(SwarmbusError, match="no such file"):
        pb.resolve_worlds(["nowhere.toml"])


def test_runs_are_judged_against_the_optimum_and_give_eta() -> None:
    cases = pb.resolve_worlds(["gen:rooms:2"])
    specs = [pb.parse_planner("orrt_star"), pb.parse_planner("rrt_star:c_h=0,iterations=300"),
             pb.parse_planner("visgraph")]
    runs = pb.bench_planners(cases, specs, seeds=1, queries=2, warm=False)
    assert len(runs) == 6 and all(math.isnan(r.warm_time_s) for r in runs)
    by = {(r.planner, r.query): r for r in runs}
    for q in (0, 1):
        assert by[("visgraph", q)].ratio == 1.0
        assert by[("orrt_star", q)].keeps_buffer and by[("orrt_star", q)].ratio <= 1.02
        assert by[("rrt_star:c_h=0,iterations=300", q)].sigma_um == 0.0  # held to its own (zero) buffer
    rows = {(r["family"], r["planner"]): r for r in pb.eta(runs)}
    assert rows[("all", "visgraph")]["eta_max"] <= 1.0 and rows[("rooms", "visgraph")]["n"] == 2
    assert rows[("all", "rrt_star:c_h=0,iterations=300")]["n"] <= 2
