"""The predictive selectors (`intercept`, `tour`): meetings with moving targets, visiting orders, and the
planner's aim-point contract."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from swarmbus_plugins.planners.plugins import VisGraph
from swarmbus_plugins.prediction import Arena, trajectory
from swarmbus_plugins.selectors import InterceptSelector, TourSelector, choose_intercept
from swarmbus_plugins.selectors.reckoning import Forecast, Meeting, best_tour, chain, makespan, meet
from swarmbus_plugins.selectors.travel import TravelMap

from swarmbus.config.world import World, rect
from swarmbus.config.world_source import open_world
from swarmbus.contract.messages import Aim, Aims, Candidates, PlannedPath, Swarm, Target, Targets
from swarmbus.contract.testing import make_plugin

OPEN = World("open-4x3", (4000.0, 3000.0))
TIMES = np.arange(0.0, 240.0 + 1e-9, 0.5)


def forecast(world: World, tid: int, x: float, y: float, vx: float, vy: float) -> Forecast:
    traj = trajectory(Arena(world), x, y, vx, vy, 104.0, 240.0)
    return Forecast(tid, TIMES, traj.at(TIMES), 104.0)


@pytest.fixture(scope="module")
def open_map() -> TravelMap:
    return TravelMap(OPEN, 175.0)


def test_a_target_moving_away_is_met_when_the_faster_swarm_closes_the_gap(open_map: TravelMap) -> None:
    # The travel map's bound: 2.7 % of the distance plus a cell's half diagonal at either end (56 um).
    def tol(d_um: float, closing_um_s: float) -> float:
        return (0.027 * d_um + 56.6) / closing_um_s

    fc = forecast(OPEN, 1, 1500.0, 1500.0, 10.0, 0.0)
    m = meet(open_map, (500.0, 1500.0), 0.0, fc, 40.0, 0.0)
    assert m.reachable and m.t_s == pytest.approx(1000.0 / 30.0, abs=tol(1333.0, 30.0))
    assert m.t_s >= 1000.0 / 30.0 - 0.5  # the map never shortens a straight run
    assert m.xy_um[0] == pytest.approx(1500.0 + 10.0 * m.t_s, abs=1.0)
    toward = meet(open_map, (500.0, 1500.0), 0.0, forecast(OPEN, 2, 1500.0, 1500.0, -10.0, 0.0), 40.0, 52.0)
    assert toward.t_s == pytest.approx((1000.0 - 52.0) / 50.0, abs=tol(800.0, 50.0))
    # Leaving later from there: the meeting is later by about as much.
    later = meet(open_map, (500.0, 1500.0), 10.0, fc, 40.0, 0.0)
    assert later.t_s == pytest.approx(10.0 + (1000.0 + 100.0) / 30.0, abs=tol(1466.0, 30.0))


def test_unreachable_targets_are_reported_with_the_reason(open_map: TravelMap) -> None:
    fleeing = meet(open_map, (500.0, 1500.0), 0.0, forecast(OPEN, 3, 1000.0, 1500.0, 0.0, 0.0), 0.0001, 0.0)
    assert not fleeing.reachable and "horizon" in fleeing.reason
    # A target inside a closed room (walls all round) cannot be reached from outside.
    room = World("room", (3000.0, 3000.0), (rect(1500, 1500, 2500, 1600), rect(1500, 2400, 2500, 2500),
                                            rect(1500, 1500, 1600, 2500), rect(2400, 1500, 2500, 2500)))
    inside = forecast(room, 4, 2000.0, 2000.0, 5.0, 3.0)
    m = meet(TravelMap(room, 175.0), (500.0, 500.0), 0.0, inside, 40.0, 52.0)
    assert not m.reachable and "walled off" in m.reason


def test_the_immediate_target_changes_only_for_a_clear_gain() -> None:
    at = np.zeros(2)
    direct = {1: Meeting(1, 50.0, at), 2: Meeting(2, 48.0, at), 3: Meeting(3, math.inf, at, "no")}
    assert choose_intercept(direct, None, 3.0) == 2
    assert choose_intercept(direct, 1, 3.0) == 1  # 2 s sooner is within the hysteresis
    assert choose_intercept(direct, 1, 1.0) == 2
    assert choose_intercept(direct, 3, 3.0) == 2  # the current one became unreachable
    assert choose_intercept({3: direct[3]}, None, 3.0) is None


@pytest.mark.parametrize("seed", range(4))
def test_the_tour_is_the_best_of_every_order(seed: int) -> None:
    """Fresh cases from a seeded generator in the default maze: three targets at random free places with
    random headings at 16 um/s; the exhaustive tour equals the best over all six orders."""
    world = open_world("maze-default")
    travel = TravelMap(world, 175.0)
    rng = np.random.default_rng(100 + seed)
    free = world.raster(5.0)
    pts = []
    while len(pts) < 4:
        p = rng.uniform(150.0, 2850.0, 2)
        if free.clearance_at(p[None])[0] >= 180.0:
            pts.append(p)
    fcs = {}
    for i, p in enumerate(pts[1:]):
        a = rng.uniform(-math.pi, math.pi)
        fcs[i] = forecast(world, i, p[0], p[1], 16.0 * math.cos(a), 16.0 * math.sin(a))
    order, legs = best_tour(travel, pts[0], fcs, 40.0, 52.0)
    spans = {perm: makespan(chain(travel, pts[0], fcs, perm, 40.0, 52.0), 3)
             for perm in itertools.permutations(range(3))}
    assert makespan(legs, 3) == pytest.approx(min(spans.values()))
    assert sorted(order) == [0, 1, 2]
    # The heuristic for many targets keeps every target once and never does worse than greedy.
    assert sorted(best_tour(travel, pts[0], fcs, 40.0, 52.0, exhaustive_max=1)[0]) == [0, 1, 2]


def _inputs(world: World) -> tuple[Swarm, Targets, Candidates]:
    swarm = Swarm(stamp_ns=10_000_000_000, x_um=500.0, y_um=1500.0, length_um=200.0, confidence=1.0)
    targets = Targets(stamp_ns=10_000_000_000, targets=[
        Target(id=0, x_um=1500.0, y_um=1500.0, radius_um=104.0, vx_um_s=12.0, vy_um_s=0.0),   # fleeing
        Target(id=1, x_um=2300.0, y_um=1500.0, radius_um=104.0, vx_um_s=-15.0, vy_um_s=0.0),  # approaching
        Target(id=2, x_um=3500.0, y_um=2500.0, radius_um=104.0, active=False)])
    paths = [PlannedPath(target_id=t.id, points_um=[(500.0, 1500.0), (t.x_um, t.y_um)], length_um=t.x_um - 500.0,
                         plan_time_s=0.0) for t in targets.targets[:2]]
    return swarm, targets, Candidates(stamp_ns=9_600_000_000, paths=paths, sigma_h_um=175.0)


@pytest.mark.parametrize("cls", [InterceptSelector, TourSelector])
def test_the_selector_nodes_choose_the_earliest_meeting_and_publish_aims(cls: type) -> None:
    plugin, node = make_plugin(cls, world=OPEN)
    swarm, targets, cands = _inputs(OPEN)
    plugin.on_message("swarm", swarm)
    plugin.on_message("targets", targets)
    plugin.on_message("candidates", cands)
    out = node.last("path")
    # Target 0 is nearer now (the shortest path), but target 1 comes towards the swarm: met sooner.
    assert out.target_id == 1 and out.pending_ids == [0]
    by_id = {i.target_id: i for i in out.intercepts}
    assert set(by_id) == {0, 1} and by_id[1].t_s < by_id[0].t_s and all(i.reachable for i in out.intercepts)
    assert out.order[0] == 1 and out.select_time_s > 0.0
    aims = node.last("aim")
    assert isinstance(aims, Aims) and {a.target_id for a in aims.aims} == {0, 1}
    aim1 = next(a for a in aims.aims if a.target_id == 1)
    assert aim1.x_um < 2300.0 and aim1.y_um == pytest.approx(1500.0, abs=1.0)  # where it will be met
    if cls is TourSelector:
        assert out.order == [1, 0] and out.makespan_s >= by_id[0].t_s - 3.0  # within the map's error


def test_the_planner_plans_to_a_fresh_aim_point_and_to_the_target_otherwise() -> None:
    planner, node = make_plugin(VisGraph, world=OPEN)
    swarm, targets, _ = _inputs(OPEN)
    planner.on_message("swarm", swarm)
    planner.on_message("targets", targets)
    planner.on_message("aim", Aims(stamp_ns=10_000_000_000, aims=[Aim(target_id=1, x_um=1900.0, y_um=1500.0)]))
    planner.on_tick(10_500_000_000)
    goals = {p.target_id: p.goal_um for p in node.last("candidates").paths}
    assert goals == {0: (1500.0, 1500.0), 1: (1900.0, 1500.0)}
    assert node.last("candidates").paths[1].points_um[-1] == pytest.approx((1900.0, 1500.0))
    planner.on_tick(13_000_000_000)  # the aim is 3 s old, past its 2 s validity
    assert {p.target_id: p.goal_um for p in node.last("candidates").paths}[1] == (2300.0, 1500.0)
