"""ORRT* (Algorithm 1): each step alone, then the whole planner against the exact optimum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.planners.geometry import Workspace, blocked_by_points, path_length
from swarmbus_plugins.planners.orrt import (
    biased_sampling,
    choose_parent,
    collision_buffer_layer,
    collision_check,
    corner_arc,
    corner_vertices,
    grow_tree,
    init_tree,
    insert_node,
    layer_pairs,
    near_area,
    nearest,
    orrt_star,
    orrt_star_warm,
    rewire,
    shortest_through_layers,
    smoothing,
    steer,
    triangle_inequality,
)
from swarmbus_plugins.planners.visgraph import VisibilityGraph

from swarmbus.config.world import world_from_dict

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


def test_choose_parent_checks_only_what_can_matter(ws: Workspace) -> None:
    # the same parent and the same rewiring as checking every near node, on a real grown tree
    tree, _ = grow_tree(ws, np.array([250.0, 250.0]), np.array([1750.0, 250.0]), 100.0,
                        np.random.default_rng(0), K=150, K_max=150, r=500.0, step_um=300.0, goal_bias=0.1)
    rng = np.random.default_rng(1)
    for x_new in rng.uniform([150, 150], [1850, 1050], size=(40, 2)):
        if not ws.points_valid(x_new, 100.0)[0]:
            continue
        near = near_area(tree, x_new, 500.0)
        if len(near) == 0:
            continue
        seen = ws.segments_valid(tree.nodes[near], np.broadcast_to(x_new, (len(near), 2)), 100.0)
        if not seen.any():
            continue
        i_near = int(near[np.flatnonzero(seen)[np.argmin(np.linalg.norm(tree.nodes[near[seen]] - x_new, axis=1))]])
        best, visible, dist = choose_parent(tree, ws, near, i_near, x_new, 100.0)
        exhaustive = near[seen][np.argmin((tree.cost[near] + dist)[seen])]
        assert tree.cost[best] + np.linalg.norm(tree.nodes[best] - x_new) == pytest.approx(
            tree.cost[exhaustive] + np.linalg.norm(tree.nodes[exhaustive] - x_new))
        assert np.array_equal(visible[visible >= 0] == 1, seen[visible >= 0])  # what it checked is right
        c_new = tree.cost[best] + np.linalg.norm(tree.nodes[best] - x_new)
        improvable = seen & (c_new + dist < tree.cost[near] - 1e-9)
        assert (visible[improvable] == 1).all()  # every node Rewire could improve was checked


@pytest.mark.parametrize("K", [5, 120])  # K = 5: most of the tree grows in the exploration past K
def test_lookahead_batches_grow_the_same_tree(ws: Workspace, K: int) -> None:
    kw = dict(K=K, K_max=2000, r=500.0, step_um=300.0, goal_bias=0.1, min_spacing_um=30.0)
    start, goal = np.array([250.0, 250.0]), np.array([1750.0, 250.0])
    one, k1 = grow_tree(ws, start, goal, 120.0, np.random.default_rng(4), lookahead=1, **kw)
    many, k16 = grow_tree(ws, start, goal, 120.0, np.random.default_rng(4), lookahead=16, **kw)
    assert k1 == k16 and one.n == many.n and one.goal_index == many.goal_index
    assert np.array_equal(one.nodes[:one.n], many.nodes[:many.n])
    assert np.array_equal(one.parent[:one.n], many.parent[:many.n])


def test_min_spacing_keeps_tree_nodes_apart(ws: Workspace) -> None:
    goal = np.array([1750.0, 250.0])
    tree, _ = grow_tree(ws, np.array([250.0, 250.0]), goal, 120.0, np.random.default_rng(2), K=400, K_max=400,
                        r=500.0, step_um=300.0, goal_bias=0.1, min_spacing_um=60.0)
    nodes = tree.nodes[:tree.n]
    nodes = nodes[~np.all(nodes == goal, axis=1)]
    d = np.linalg.norm(nodes[:, None] - nodes[None], axis=2) + np.eye(len(nodes)) * 1e9
    # a partial Steer step may end nearer than the spacing to another node, never at a dropped sample
    assert np.median(d.min(axis=1)) >= 60.0
    dense, _ = grow_tree(ws, np.array([250.0, 250.0]), goal, 120.0, np.random.default_rng(2), K=400, K_max=400,
                         r=500.0, step_um=300.0, goal_bias=0.1)
    assert tree.n < dense.n


@settings(max_examples=40, deadline=None)
@given(st.tuples(st.floats(0, 2000), st.floats(0, 1200)), st.tuples(st.floats(0, 2000), st.floats(0, 1200)),
       st.floats(1.0, 200.0))
def test_blocked_by_points_never_blocks_a_valid_segment(p: tuple, q: tuple, sigma: float) -> None:
    ws = Workspace.from_world(world_from_dict(MAZE, "s-maze"))
    a, b = np.array([p]), np.array([q])
    if blocked_by_points(a, b, ws.convex_corners[:, :2], sigma)[0]:
        assert not ws.segments_valid(a, b, sigma)[0]


def test_layer_pairs_follow_the_window() -> None:
    pairs = {tuple(p) for p in layer_pairs([1, 2, 2, 1], 1)}
    assert pairs == {(0, 1), (0, 2), (1, 2), (1, 3), (1, 4), (2, 3), (2, 4), (3, 4), (3, 5), (4, 5)}
    wide = {tuple(p) for p in layer_pairs([1, 2, 2, 1], 1, end_window=2)}
    assert wide - pairs == {(0, 3), (0, 4), (1, 5), (2, 5)}


def test_shortest_through_layers_merges_repeated_nodes(ws: Workspace) -> None:
    a, b, c = np.array([[300.0, 300.0]]), np.array([[300.0, 1000.0]]), np.array([[1000.0, 1000.0]])
    # b appears in two layers; the path uses it once
    out = shortest_through_layers(ws, [a, np.concatenate([b, [[400.0, 600.0]]]), b, c], 50.0, 1)
    assert out is not None and len(out) == 3 and np.array_equal(out[1], b[0])


def test_corner_vertices_reduce_a_path_to_one_vertex_per_corner(ws: Workspace) -> None:
    sigma = 120.0
    start, goal = np.array([250.0, 250.0]), np.array([1750.0, 250.0])
    res = orrt_star(ws, start, goal, sigma, np.random.default_rng(3), K=200, K_max=4000, r=500.0, step_um=300.0)
    verts = corner_vertices(ws, res.points, sigma, 40.0)
    assert len(res.points) > 10 and len(verts) == 3  # over the first wall (two corners), under the second
    corners = ws.convex_corners[:, :2]
    assert len({int(np.argmin(np.linalg.norm(corners - v, axis=1))) for v in verts}) == 3


def test_warm_replan_follows_small_moves_and_gives_up_on_a_new_route(ws: Workspace) -> None:
    sigma = 120.0
    start, goal = np.array([250.0, 250.0]), np.array([1750.0, 250.0])
    cold = orrt_star(ws, start, goal, sigma, np.random.default_rng(3), K=200, K_max=4000, r=500.0, step_um=300.0)
    graph = VisibilityGraph.build(ws, sigma)
    s2, g2 = start + [30.0, 25.0], goal + [-20.0, 30.0]
    warm = orrt_star_warm(ws, cold.points, s2, g2, sigma, r=500.0)
    assert warm is not None and warm.iterations == 0
    assert np.array_equal(warm.points[0], s2) and np.array_equal(warm.points[-1], g2)
    assert ws.path_valid(warm.points, sigma)
    assert path_length(warm.points) <= 1.01 * path_length(graph.shortest_path(s2, g2))
    # the target jumped behind the second wall: the old corners cannot lead there
    assert orrt_star_warm(ws, cold.points, s2, np.array([1750.0, 1000.0]), sigma, r=500.0) is None


def test_segments_valid_is_exact_at_the_border_and_for_points(ws: Workspace) -> None:
    p = np.array([[150.0, 150.0], [150.0, 150.0], [1900.0, 1100.0], [-5.0, 600.0], [300.0, 1000.0]])
    q = np.array([[150.0, 150.0], [-10.0, 150.0], [2100.0, 1100.0], [-5.0, 700.0], [300.0, 1000.0]])
    assert ws.segments_valid(p, q, 100.0).tolist() == [True, False, False, False, True]
    assert ws.segments_valid(p[0], q, 0.0).tolist() == [True, False, False, False, True]  # broadcast one end
    pts = np.random.default_rng(0).uniform(-100, 2100, size=(200, 2))
    assert np.array_equal(ws.segments_valid(pts, pts, 80.0), ws.points_valid(pts, 80.0))


def test_a_walled_off_goal_fails_with_the_reason() -> None:
    from swarmbus.config.registry import registry
    from swarmbus.config.world import world_from_dict
    from swarmbus.contract.params import build_params

    world = world_from_dict({"size_um": [2000, 1200], "walls": [{"rect": [900, 0, 1100, 1200]}]}, "split")
    cls = registry().plugin("orrt_star").cls
    res = cls.plan_once(build_params(cls, {"K_max": 300}, where="orrt_star"), world, (250.0, 600.0),
                        (1750.0, 600.0), 200.0, 0)
    assert not res.success and "K_max = 300" in res.reason and "walled off" in res.reason


@pytest.mark.parametrize("kind", ["maze", "polygons", "spiral"])
def test_raster_screen_leaves_every_validity_answer_exact(kind: str) -> None:
    # the clearance raster settles most point and segment checks; each answer must equal GEOS's alone, on
    # axis-aligned walls, diagonal polygon walls and thin arms, for several buffers
    import shapely
    from swarmbus_plugins.planners.geometry import buffer_threshold
    from swarmbus_plugins.worlds.generate import generate

    ws = Workspace.from_world(generate(kind, 5, (2500.0, 2500.0)))
    rng = np.random.default_rng(1)
    for sigma in (0.0, 60.0, 175.0):
        thr = buffer_threshold(sigma)
        pts = rng.uniform(-50, 2550, size=(4000, 2))
        exact = ws._inside(pts) & ~shapely.dwithin(shapely.points(pts), ws.obstacle, thr)
        assert np.array_equal(ws.points_valid(pts, sigma), exact)
        p = rng.uniform(0, 2500, size=(4000, 2))
        q = np.clip(p + rng.normal(0, 400, size=p.shape), 0, 2500)
        exact = ~shapely.dwithin(shapely.linestrings(np.stack([p, q], axis=1)), ws.obstacle, thr)
        assert np.array_equal(ws.segments_valid(p, q, sigma), exact)
        t = ws.blocked_beyond(p, q, sigma)  # where the raster proves a step blocked, GEOS agrees
        hit = np.isfinite(t)
        assert hit.any() or sigma == 0.0  # a buffer of 0 leaves the raster nothing to prove
        assert not ws.segments_exact(p[hit], p[hit] + (q[hit] - p[hit]) * t[hit, None], sigma).any()
