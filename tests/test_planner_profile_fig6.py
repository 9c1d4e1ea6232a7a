"""The Fig. 6 profiles give RRT* matched budgets that a fixed seed reproduces (docs/studies.md, Fig. 6)."""

from __future__ import annotations

from pathlib import Path

import pytest
from swarmbus_plugins.planners.plugins import RRTStar

from swarmbus.config.profile import load_profile
from swarmbus.config.registry import registry
from swarmbus.contract.params import build_params

AB = Path(__file__).resolve().parents[1] / "profiles" / "ab"
VARIANTS = {"planner-rrt-equal-time.toml": 0.0, "planner-rrt-buffered-equal-time.toml": 1.75,
            "planner-rrt-rate.toml": 0.0, "planner-rrt-buffered-rate.toml": 1.75}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_each_rrt_variant_has_a_hard_iteration_budget_and_differs_from_orrt_only_in_the_planner(name: str) -> None:
    prof, orrt = load_profile(AB / name), load_profile(AB / "planner-orrt.toml")
    spec = prof.nodes["planner"]
    assert spec.plugin == "rrt_star" and spec.params["c_h"] == VARIANTS[name]
    params = build_params(RRTStar, spec.params, where=name)
    # A time budget would make a run depend on the machine; the iteration budget is exact.
    assert params.iterations == params.max_iterations > 0
    assert params.cpu_budget_s == 0 and params.time_budget_s == 0
    assert {k: v for k, v in prof.data.items() if k not in ("nodes", "description")} == \
        {k: v for k, v in orrt.data.items() if k not in ("nodes", "description")}
    assert {n: s for n, s in prof.data["nodes"].items() if n != "planner"} == \
        {n: s for n, s in orrt.data["nodes"].items() if n != "planner"}


def test_the_budgets_plan_the_same_path_twice_and_the_short_one_fails_a_long_query() -> None:
    """Corner to corner in the micromaze: the 0.5 s budget (3795 iterations) finds the same path twice;
    ORRT*'s equal time (978 iterations) is too short for this query and says which budget ran out."""
    world = registry().worlds["maze-default"]()

    def plan(name: str) -> list:
        params = build_params(RRTStar, load_profile(AB / name).nodes["planner"].params, where=name)
        return [RRTStar.plan_once(params, world, (300.0, 300.0), (2700.0, 2700.0), 200.0, seed=1) for _ in range(2)]

    rate = plan("planner-rrt-buffered-rate.toml")
    assert rate[0].success and len(rate[0].points_um) > 2 and rate[0].points_um == rate[1].points_um
    short = plan("planner-rrt-buffered-equal-time.toml")
    assert not short[0].success and "max_iterations = 978" in short[0].reason
    assert short[0].points_um == short[1].points_um
