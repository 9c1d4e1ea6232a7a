"""ORRT* (Algorithm 1): each step alone, then the whole planner against the exact optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.planners.geometry import Workspace, path_length
from swarmbus_plugins.planners.orrt import (
    biased_sampling,
    choose_parent,
    collision_buffer_layer,
    collision_check,
    corner_arc,
    init_tree,
    insert_node,
    near_area,
    nearest,
    orrt_star,
    rewire,
    smoothing,
    steer,
    triangle_inequality,
)
from swarmbus_plugins.planners.visgraph import VisibilityGraph

from swarmbus.world import world_from_dict

# Two walls from opposite sides make an S-shaped corridor.
MAZE = {"size_um": [2000, 1200], "walls": [{"rect": [600, 0, 700, 800]}, {"rect": [1300, 400, 1400, 1200]}]}


@pytest.fixture(scope="module")
def ws() -> Workspace:
    return Workspace.from_world(world_from_dict(MAZE, "s-maze"))


def test_collision_buffer_layer_is_eq_1() -> None:
    assert collision_buffer_layer(1.5, 200.0) == pytest.approx(150.0)
    assert collision_buffer_layer(2.0, 120.0) == pytest.approx(120.0)


def test_nearest_and_near_area() -> None:
    tree = init_tree(np.array([0.0, 0.0]), 8)
    for p in ([10.0, 0.0], [0.0, 30.0], [100.0, 100.0]):
        insert_node(tree, np.array(p), 0)
    assert nearest(tree, np.array([12.0, 1.0])) == 1
    assert sorted(near_area(tree, np.array([0.0, 0.0]), 31.0)) == [0, 1, 2]


def test_steer_moves_at_most_one_step_towards_the_sample() -> None:
    near, rand = np.array([0.0, 0.0]), np.array([300.0, 400.0])
    new = steer(rand, near, 100.0)
    assert np.linalg.norm(new - near) == pytest.approx(100.0)
    assert np.allclose(new / np.linalg.norm(new), rand / 500.0)
    assert np.array_equal(steer(rand, near, 1000.0), rand)


def test_collision_check_is_exact_at_a_wall_corner(ws: Workspace) -> None:
    # The segment passes the corner (700, 800) at 99 um; a check sampling every 50 um would see >= 99.7 um.
    sigma = 100.0
    a, b = np.array([500.0, 899.0]), np.array([900.0, 899.0])
    assert not collision_check(ws, a, b, sigma)
    assert collision_check(ws, a + [0, 2.0], b + [0, 2.0], sigma)


def test_choose_parent_and_rewire_minimise_cost_to_come(ws: Workspace) -> None:
    tree = init_tree(np.array([100.0, 1000.0]), 16)
    detour = insert_node(tree, np.array([100.0, 1100.0]), 0)
    far = insert_node(tree, np.array([400.0, 1100.0]), detour)
    x_new = np.array([300.0, 1000.0])
    near = near_area(tree, x_new, 500.0)
    best, visible, dist = choose_parent(tree, ws, near, far, x_new, 50.0)
    assert best == 0  # straight from the root beats the detour
    new = insert_node(tree, x_new, best)
    leaf = insert_node(tree, np.array([500.0, 1150.0]), far)
    before = tree.cost[leaf]
    near = near_area(tree, x_new, 500.0)
    _, visible, dist = choose_parent(tree, ws, near, best, x_new, 50.0)
    assert rewire(tree, near, visible, dist, new, ws, 50.0) >= 1
    assert tree.parent[far] == new
    assert tree.cost[far] == pytest.approx(200.0 + math.hypot(100.0, 100.0))
    assert tree.cost[leaf] < before
    for i in range(1, tree.n):  # every cost-to-come stays consistent with its (possibly new) parent
        p = tree.parent[i]
        assert tree.cost[i] == pytest.approx(tree.cost[p] + np.linalg.norm(tree.nodes[i] - tree.nodes[p]))


def test_triangle_inequality_drops_a_node_only_when_the_third_side_is_free(ws: Workspace) -> None:
    free = np.array([[100.0, 1000.0], [300.0, 1100.0], [500.0, 1000.0]])
    assert len(triangle_inequality(ws, free, 50.0)) == 2  # eq. 3: |x1 x3| < |x1 x2| + |x2 x3|
    around = np.array([[300.0, 300.0], [650.0, 1000.0], [1000.0, 300.0]])
    out = triangle_inequality(ws, around, 50.0)
    assert len(out) == 3 and np.array_equal(out, around)


def test_biased_nodes_lie_on_the_buffer_edge(ws: Workspace) -> None:
    sigma, gap = 100.0, 0.5
    corner = ws.convex_corners[np.argmin(np.linalg.norm(ws.convex_corners[:, :2] - [700, 800], axis=1))]
    arc = corner_arc(corner, sigma, gap)
    assert np.allclose(np.linalg.norm(arc - corner[:2], axis=1), sigma + gap)
    assert ws.path_valid(arc, sigma)  # the chords between neighbours keep the buffer too
    path = np.array([[300.0, 300.0], [650.0, 1000.0], [1000.0, 300.0]])
    layers = biased_sampling(ws, path, sigma, 400.0, gap)
    assert len(layers) == 3 and len(layers[1]) > 1
    assert ws.points_valid(layers[1], sigma).all()
    assert (ws.clearance(layers[1][1:]) <= sigma + gap + 1e-6).all()


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(150, 1850), st.floats(150, 1050)), min_size=3, max_size=8))
def test_smoothing_never_lengthens_and_keeps_the_buffer(pts: list[tuple[float, float]]) -> None:
    ws = Workspace.from_world(world_from_dict({"size_um": [2000, 1200]}, "open"))
    path = np.array(pts)
    out = smoothing(ws, path, 100.0, 3, 50.0)
    assert path_length(out) <= path_length(path) + 1e-6
    assert np.array_equal(out[0], path[0]) and np.array_equal(out[-1], path[-1])
    assert ws.path_valid(out, 100.0) == ws.path_valid(path, 100.0) or ws.path_valid(out, 100.0)


def test_orrt_star_is_near_optimal_valid_and_reproducible(ws: Workspace) -> None:
    sigma = 120.0
    start, goal = np.array([250.0, 250.0]), np.array([1750.0, 250.0])
    optimum = path_length(VisibilityGraph.build(ws, sigma).shortest_path(start, goal))
    kw = dict(K=200, K_max=4000, r=500.0, step_um=300.0, goal_bias=0.1)
    res = orrt_star(ws, start, goal, sigma, np.random.default_rng(3), **kw)
    assert res.success
    assert ws.path_valid(res.points, sigma) and ws.path_clearance(res.points) >= sigma - 1e-6
    assert path_length(res.points) <= 1.01 * optimum
    assert list(res.stage_lengths) == ["rrt", "triangle", "biased", "smoothing"]
    assert res.stage_lengths["triangle"] <= res.stage_lengths["rrt"] + 1e-9
    again = orrt_star(ws, start, goal, sigma, np.random.default_rng(3), **kw)
    assert np.array_equal(res.points, again.points)
    raw = orrt_star(ws, start, goal, sigma, np.random.default_rng(3), triangle=False, biased=False, smooth=False,
                    **kw)
    assert list(raw.stage_lengths) == ["rrt"] and path_length(raw.points) > path_length(res.points)


def test_orrt_star_reports_failure_when_the_goal_is_walled_off() -> None:
    closed = {"size_um": [1000, 1000], "walls": [{"rect": [450, 0, 550, 1000]}]}
    ws = Workspace.from_world(world_from_dict(closed, "closed"))
    res = orrt_star(ws, np.array([200.0, 500.0]), np.array([800.0, 500.0]), 50.0, np.random.default_rng(0),
                    K=50, K_max=300, r=300.0, step_um=200.0)
    assert not res.success
