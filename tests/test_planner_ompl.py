"""OMPL planners on the exact workspace: valid paths, reproducible runs, and a quiet interpreter exit."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from swarmbus_plugins.planners.geometry import Workspace
from swarmbus_plugins.planners.ompl_backend import PLANNERS, UNUSABLE, plan_ompl
from swarmbus_plugins.planners.plugins import OMPLPlanner, RRTStar

from swarmbus.config.registry import registry
from swarmbus.config.world import world_from_dict
from swarmbus.contract.params import build_params

WORLD = world_from_dict({"size_um": [2000, 1200], "walls": [{"rect": [600, 0, 700, 800]},
                                                            {"rect": [1300, 400, 1400, 1200]}]}, "s-maze")


@pytest.fixture(scope="module")
def ws() -> Workspace:
    return Workspace.from_world(WORLD)


@pytest.mark.parametrize("planner", ["RRTstar", "BITstar", "RRTConnect"])
def test_paths_keep_the_buffer_exactly(ws: Workspace, planner: str) -> None:
    sigma = 100.0
    res = plan_ompl(ws, np.array([250.0, 250.0]), np.array([1750.0, 250.0]), sigma, planner, seed=2,
                    iterations=1500, simplify="bspline")
    assert res.success and res.tree_size > 0
    assert ws.path_valid(res.points, sigma)
    assert ws.path_clearance(res.points) >= sigma - 1e-6


def test_same_seed_same_path(ws: Workspace) -> None:
    a = plan_ompl(ws, np.array([250.0, 250.0]), np.array([1750.0, 250.0]), 50.0, "RRTstar", 11, iterations=400)
    b = plan_ompl(ws, np.array([250.0, 250.0]), np.array([1750.0, 250.0]), 50.0, "RRTstar", 11, iterations=400)
    assert a.success and np.array_equal(a.points, b.points)


def test_an_iteration_budget_is_hard_and_reproducible(ws: Workspace) -> None:
    """iterations = max_iterations = N runs exactly N iterations (the Fig. 6 profiles' matched budget): too
    few fail instead of running on to a first solution, and a fixed seed gives the same path."""
    start, goal = np.array([250.0, 250.0]), np.array([1750.0, 250.0])
    few = plan_ompl(ws, start, goal, 50.0, "RRTstar", 3, iterations=5, max_iterations=5)
    assert not few.success and few.iterations == 6  # five iterations and the check that ended them
    a = plan_ompl(ws, start, goal, 50.0, "RRTstar", 3, iterations=1500, max_iterations=1500)
    b = plan_ompl(ws, start, goal, 50.0, "RRTstar", 3, iterations=1500, max_iterations=1500)
    assert a.success and a.iterations == 1501 and np.array_equal(a.points, b.points)


def test_a_cpu_budget_is_honoured_on_a_busy_machine(ws: Workspace) -> None:
    """cpu_budget_s counts the planning thread's CPU time: the query runs at least that long in CPU time
    and stops soon after (0.5 s margin: one iteration takes well under a millisecond)."""
    import time

    t0 = time.thread_time()
    res = plan_ompl(ws, np.array([250.0, 250.0]), np.array([1750.0, 250.0]), 50.0, "RRTstar", 4,
                    cpu_budget_s=0.3)
    spent = time.thread_time() - t0
    assert res.success and res.iterations > 10
    assert 0.3 <= spent <= 0.3 + 0.5


def test_the_plugin_reports_which_budget_ran_out() -> None:
    params = build_params(RRTStar, {"iterations": 3, "max_iterations": 3}, where="rrt_star")
    res = RRTStar.plan_once(params, WORLD, (250.0, 250.0), (1750.0, 250.0), 200.0, 0)
    assert not res.success and "max_iterations = 3" in res.reason


def test_unknown_planner_is_refused(ws: Workspace) -> None:
    with pytest.raises(ValueError, match="known"):
        plan_ompl(ws, np.array([250.0, 250.0]), np.array([1750.0, 250.0]), 0.0, "AORRTC", 0)


@pytest.mark.slow
def test_no_reference_leak_warnings_at_exit() -> None:
    code = ("import numpy as np; from swarmbus.config.world import world_from_dict; "
            "from swarmbus_plugins.planners.geometry import Workspace; "
            "from swarmbus_plugins.planners.ompl_backend import plan_ompl; "
            "ws = Workspace.from_world(world_from_dict({'size_um': [1000, 1000]}, 'o')); "
            "r = plan_ompl(ws, np.array([100.0, 100.0]), np.array([900.0, 900.0]), 10.0, 'RRTstar', 1, "
            "iterations=200); print(r.success)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "True"
    assert "leak" not in out.stderr


@pytest.mark.parametrize("planner", PLANNERS)
def test_every_offered_planner_finds_a_path_in_the_default_maze_with_defaults(planner: str) -> None:
    """``swarmbus plan --planner ompl --param planner=X`` in maze-default, corner to corner."""
    world = registry().worlds["maze-default"]()
    params = build_params(OMPLPlanner, {"planner": planner}, where="ompl")
    res = OMPLPlanner.plan_once(params, world, (250.0, 250.0), (2750.0, 2750.0), 200.0, 0)
    assert res.success, res.reason
    assert res.min_clearance_um >= 175.0 - 1e-6 and res.length_um >= 7800.0


def test_the_listing_names_the_planners_left_out_and_why() -> None:
    info = {p.name: p for p in registry().plugin("ompl").params()}["planner"]
    assert set(info.choices) == set(PLANNERS)
    for name in UNUSABLE:
        assert name in info.doc
    import ompl.base as ob
    import ompl.geometric as og

    installed = {n for n in dir(og) if isinstance(getattr(og, n), type) and issubclass(getattr(og, n), ob.Planner)
                 and n[0].isupper()}
    assert installed <= set(PLANNERS) | set(UNUSABLE)  # every installed geometric planner is offered or explained


def test_a_failed_query_says_why() -> None:
    world = world_from_dict({"size_um": [2000, 1200], "walls": [{"rect": [900, 0, 1100, 1200]}]}, "split")
    params = build_params(OMPLPlanner, {"planner": "RRTConnect", "max_time_s": 0.3}, where="ompl")
    res = OMPLPlanner.plan_once(params, world, (250.0, 600.0), (1750.0, 600.0), 200.0, 0)
    assert not res.success and "no path" in res.reason and "max_time_s = 0.3 s" in res.reason
