"""The exact reference: visibility-graph shortest paths against closed-form lengths, and the geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from swarmbus_plugins.planners.geometry import Workspace, path_length
from swarmbus_plugins.planners.visgraph import VisibilityGraph

from swarmbus.config.world import world_from_dict


def around_disk(length: float, radius: float) -> float:
    """Shortest path between (-L, 0) and (L, 0) around a disk of radius R at the origin."""
    tangent = math.sqrt(length**2 - radius**2)
    return 2 * tangent + radius * (math.pi - 2 * math.acos(radius / length))


def test_round_buffer_of_a_post_matches_the_closed_form_within_0_1_percent() -> None:
    # A 2 um post buffered by 200 um is (almost exactly) a disk of radius 201 um.
    post = {"size_um": [4000, 4000], "walls": [{"rect": [1999, 1999, 2001, 2001]}]}
    ws = Workspace.from_world(world_from_dict(post, "post"))
    sigma = 200.0
    path = VisibilityGraph.build(ws, sigma).shortest_path(np.array([1500.0, 2000.0]), np.array([2500.0, 2000.0]))
    length = path_length(path)
    exact_upper = around_disk(500.0, sigma + math.sqrt(2))  # the post's corners reach 1.41 um from its centre
    exact_lower = around_disk(500.0, sigma + 1.0)
    assert exact_lower * (1 - 1e-9) <= length <= exact_upper * 1.001
    assert ws.path_clearance(path) >= sigma - 1e-6


def test_straight_line_when_visible_and_none_when_walled_off() -> None:
    ws = Workspace.from_world(world_from_dict({"size_um": [1000, 1000], "walls": [{"rect": [450, 0, 550, 1000]}]},
                                              "wall"))
    graph = VisibilityGraph.build(ws, 50.0)
    line = graph.shortest_path(np.array([100.0, 100.0]), np.array([300.0, 800.0]))
    assert len(line) == 2
    assert graph.shortest_path(np.array([100.0, 500.0]), np.array([900.0, 500.0])) is None


def test_path_around_a_wall_end_hugs_the_buffer() -> None:
    maze = {"size_um": [2000, 1200], "walls": [{"rect": [950, 0, 1050, 800]}]}
    ws = Workspace.from_world(world_from_dict(maze, "wall-end"))
    sigma = 100.0
    path = VisibilityGraph.build(ws, sigma).shortest_path(np.array([500.0, 300.0]), np.array([1500.0, 300.0]))
    assert ws.path_valid(path, sigma)
    assert ws.path_clearance(path) == pytest.approx(sigma, abs=0.5)
    # lower bound: two tangents to the corners' circles plus the half-turn around the 100 um wall end
    assert path_length(path) > 2 * math.hypot(450.0, 500.0)


def test_clearance_and_validity_are_exact() -> None:
    ws = Workspace.from_world(world_from_dict({"size_um": [1000, 1000], "walls": [{"rect": [400, 400, 600, 600]}]},
                                              "box"))
    assert ws.clearance(np.array([[300.0, 500.0], [500.0, 500.0], [50.0, 700.0]])) == pytest.approx([100, 0, 50])
    assert ws.points_valid(np.array([[300.0, 500.0], [299.0, 500.0 + 1e-9]]), 100.0).tolist() == [True, True]
    assert not ws.points_valid(np.array([[301.0, 500.0]]), 100.0)[0]
    assert not ws.points_valid(np.array([[1200.0, 500.0]]), 0.0)[0]  # outside the arena
    p, q = np.array([[300.0, 0.0]]), np.array([[300.0, 1000.0]])
    assert not ws.segments_valid(p, q, 100.0)[0]  # runs along the buffer but touches the border's buffer
    assert ws.segment_valid((299.0, 150.0), (299.0, 850.0), 100.0)
    assert not ws.segment_valid((301.0, 150.0), (301.0, 850.0), 100.0)


def test_snap_moves_a_point_inside_the_buffer_to_its_edge() -> None:
    ws = Workspace.from_world(world_from_dict({"size_um": [1000, 1000], "walls": [{"rect": [400, 400, 600, 600]}]},
                                              "box"))
    q = ws.snap((350.0, 500.0), 100.0)
    assert q is not None and q[0] == pytest.approx(300.0, abs=0.05) and q[1] == pytest.approx(500.0)
    assert ws.snap((500.0, 500.0), 100.0) is None  # inside the wall
