"""The planner node wrapper: replanning from the latest swarm to every active target."""

from __future__ import annotations

import numpy as np
import pytest
from swarmbus_plugins.planners import ORRTStar, RRTStar, VisGraph
from swarmbus_plugins.planners.geometry import Workspace, path_length

from swarmbus.config.world import world_from_dict
from swarmbus.contract.messages import Candidates, Swarm, Target, Targets
from swarmbus.contract.testing import make_plugin

WORLD = world_from_dict({"size_um": [2000, 1200], "walls": [{"rect": [600, 0, 700, 800]},
                                                            {"rect": [1300, 400, 1400, 1200]}]}, "s-maze")


def feed(plugin, swarm: Swarm, targets: list[Target]) -> None:
    plugin.on_message("swarm", swarm)
    plugin.on_message("targets", Targets(stamp_ns=swarm.stamp_ns, targets=targets))


def test_one_candidate_per_active_target_with_eq_5_lengths() -> None:
    plugin, node = make_plugin(ORRTStar, {"K": 100}, world=WORLD, seed=7)
    targets = [Target(id=1, x_um=1800.0, y_um=200.0, radius_um=100.0),
               Target(id=2, x_um=300.0, y_um=1000.0, radius_um=100.0),
               Target(id=3, x_um=1000.0, y_um=600.0, radius_um=100.0, active=False)]
    feed(plugin, Swarm(stamp_ns=0, x_um=250.0, y_um=250.0, length_um=120.0), targets)
    plugin.on_tick(500_000_000)
    msg = node.last("candidates")
    assert isinstance(msg, Candidates) and msg.stamp_ns == 500_000_000
    assert [p.target_id for p in msg.paths] == [1, 2]
    assert msg.sigma_h_um == pytest.approx(1.75 * 120.0 / 2)
    ws = Workspace.from_world(WORLD)
    for p in msg.paths:
        pts = np.array(p.points_um)
        assert p.success and p.planner == "orrt_star" and p.tree_size > 0 and p.plan_time_s > 0
        assert p.length_um == pytest.approx(path_length(pts))
        assert tuple(pts[0]) == (250.0, 250.0)
        assert p.min_clearance_um >= msg.sigma_h_um - 1e-6
        assert ws.path_valid(pts, msg.sigma_h_um)
    assert msg.paths[0].points_um[-1] == (1800.0, 200.0)


def test_replanning_is_deterministic_for_a_seed() -> None:
    runs = []
    for _ in range(2):
        plugin, node = make_plugin(ORRTStar, {"K": 80, "reuse_previous": True}, world=WORLD, seed=3)
        for k in range(2):
            feed(plugin, Swarm(stamp_ns=k, x_um=250.0 + 20 * k, y_um=250.0, length_um=120.0),
                 [Target(id=1, x_um=1800.0, y_um=200.0 + 10 * k, radius_um=100.0)])
            plugin.on_tick(k)
        runs.append([m.paths[0].points_um for t, m in node.published])
    assert runs[0] == runs[1]


def test_lost_swarm_or_no_active_target_publishes_empty_candidates() -> None:
    plugin, node = make_plugin(VisGraph, {}, world=WORLD)
    plugin.on_tick(0)
    assert node.last("candidates").paths == []
    feed(plugin, Swarm(stamp_ns=0, x_um=250.0, y_um=250.0, length_um=100.0, lost=True),
         [Target(id=1, x_um=1800.0, y_um=200.0, radius_um=100.0)])
    plugin.on_tick(1)
    assert node.last("candidates").paths == []
    feed(plugin, Swarm(stamp_ns=0, x_um=250.0, y_um=250.0, length_um=100.0),
         [Target(id=1, x_um=1800.0, y_um=200.0, radius_um=100.0, active=False)])
    plugin.on_tick(2)
    assert node.last("candidates").paths == []


def test_goal_inside_the_buffer_is_reached_through_the_buffer_edge() -> None:
    plugin, node = make_plugin(VisGraph, {}, world=WORLD)
    # 40 um from the wall at x = 1300 with sigma_h = 105 um: the last segment crosses the buffer
    feed(plugin, Swarm(stamp_ns=0, x_um=250.0, y_um=250.0, length_um=120.0),
         [Target(id=4, x_um=1260.0, y_um=900.0, radius_um=100.0)])
    plugin.on_tick(0)
    path = node.last("candidates").paths[0]
    assert path.success and path.points_um[-1] == (1260.0, 900.0)
    assert path.min_clearance_um == pytest.approx(40.0, abs=0.01)


def test_rrt_star_has_no_buffer_by_default() -> None:
    plugin, node = make_plugin(RRTStar, {"iterations": 300}, world=WORLD, seed=1)
    feed(plugin, Swarm(stamp_ns=0, x_um=250.0, y_um=250.0, length_um=120.0),
         [Target(id=1, x_um=1800.0, y_um=200.0, radius_um=100.0)])
    plugin.on_tick(0)
    msg = node.last("candidates")
    assert msg.sigma_h_um == 0.0 and msg.paths[0].planner == "rrt_star"
    if msg.paths[0].success:
        assert Workspace.from_world(WORLD).path_valid(np.array(msg.paths[0].points_um), 0.0)


def test_replans_warm_from_the_previous_path_and_periodically_fresh() -> None:
    plugin, node = make_plugin(ORRTStar, {"K": 100, "cold_every": 2, "reuse_previous": True}, world=WORLD, seed=5)
    ws = Workspace.from_world(WORLD)
    counts = []
    for k in range(5):
        targets = [Target(id=1, x_um=1800.0, y_um=200.0 + 10 * k, radius_um=100.0),
                   Target(id=2, x_um=300.0 + 15 * k, y_um=1000.0, radius_um=100.0)]
        feed(plugin, Swarm(stamp_ns=k, x_um=250.0 + 20 * k, y_um=250.0, length_um=120.0), targets)
        plugin.on_tick(k)
        msg = node.last("candidates")
        assert all(p.success and ws.path_valid(np.array(p.points_um), msg.sigma_h_um) for p in msg.paths)
        counts.append(dict(plugin.warm_counts))
    assert counts[0] == {1: 0, 2: 0}  # the first plans are cold
    assert counts[1] == {1: 1, 2: 1}  # then warm
    # a second opinion on each new route, one target per cycle, then fresh after two warm replans
    assert counts[2] == {1: 0, 2: 2} and counts[3] == {1: 1, 2: 0}
    assert counts[4] == {1: 2, 2: 1}
    for _ in range(2):
        plugin.on_tick(9)
        counts.append(dict(plugin.warm_counts))
    assert counts[5] == {1: 0, 2: 2} and counts[6] == {1: 1, 2: 0}


def test_warm_start_falls_back_to_a_cold_plan_when_the_route_changes() -> None:
    plugin, node = make_plugin(ORRTStar, {"K": 100, "reuse_previous": True}, world=WORLD, seed=5)
    feed(plugin, Swarm(stamp_ns=0, x_um=250.0, y_um=250.0, length_um=120.0),
         [Target(id=1, x_um=1800.0, y_um=200.0, radius_um=100.0)])
    plugin.on_tick(0)
    feed(plugin, Swarm(stamp_ns=1, x_um=260.0, y_um=250.0, length_um=120.0),
         [Target(id=1, x_um=1750.0, y_um=1000.0, radius_um=100.0)])  # behind the second wall now
    plugin.on_tick(1)
    path = node.last("candidates").paths[0]
    assert plugin.warm_counts[1] == 0 and path.success
    assert path.points_um[-1] == (1750.0, 1000.0)
    assert Workspace.from_world(WORLD).path_valid(np.array(path.points_um), node.last("candidates").sigma_h_um)
