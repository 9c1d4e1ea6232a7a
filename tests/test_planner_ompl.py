"""OMPL planners on the exact workspace: valid paths, reproducible runs, and a quiet interpreter exit."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from swarmbus_plugins.planners.geometry import Workspace
from swarmbus_plugins.planners.ompl_backend import plan_ompl

from swarmbus.config.world import world_from_dict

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
