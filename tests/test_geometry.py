"""The one polyline geometry (swarmbus.contract.geometry): lengths and distances, checked against shapely."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmbus.contract.geometry import (
    as_polyline,
    point_polyline_distance,
    polyline_length,
    segment_distances,
)

coord = st.floats(-1e3, 1e3)
polylines = st.lists(st.tuples(coord, coord), min_size=2, max_size=8)
#: Coordinates on a 1 nm grid for the comparison with GEOS, which mishandles subnormal segment lengths.
grid = st.integers(-10**6, 10**6).map(lambda v: v / 1000)
grid_polylines = st.lists(st.tuples(grid, grid), min_size=2, max_size=8)


def test_length_of_a_right_angle_and_of_degenerate_polylines() -> None:
    assert polyline_length([(0.0, 0.0), (3.0, 4.0), (3.0, 10.0)]) == pytest.approx(11.0)
    assert polyline_length([(5.0, 5.0)]) == 0.0
    assert polyline_length(np.zeros((0, 2))) == 0.0
    assert polyline_length([0.0, 0.0, 0.0, 2.0]) == pytest.approx(2.0)  # a flat [x0, y0, x1, y1] sequence


def test_distance_to_a_square_from_inside_outside_and_on_it() -> None:
    square = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 0.0)]
    d = point_polyline_distance([(5.0, 5.0), (13.0, 14.0), (10.0, 3.0), (-2.0, 5.0)], square)
    assert d == pytest.approx([5.0, 5.0, 0.0, 2.0])


def test_segment_distances_are_per_segment_and_a_point_polyline_is_a_point() -> None:
    seg = segment_distances([(0.0, 1.0)], [(-1.0, 0.0), (1.0, 0.0), (1.0, 5.0)])
    assert seg.shape == (1, 2) and seg[0] == pytest.approx([1.0, 1.0])
    assert point_polyline_distance([(3.0, 4.0)], [(0.0, 0.0)])[0] == pytest.approx(5.0)
    # A repeated vertex (zero-length segment) counts as that vertex, not as a division by zero.
    assert point_polyline_distance([(0.0, 2.0)], [(0.0, 0.0), (0.0, 0.0)])[0] == pytest.approx(2.0)


@settings(max_examples=60, deadline=None)
@given(polylines, st.floats(0, 1), st.tuples(coord, coord))
def test_polyline_distance(points: list[tuple[float, float]], f: float, q: tuple[float, float]) -> None:
    poly = np.array(points)
    on = poly[0] + f * (poly[1] - poly[0])
    assert point_polyline_distance(on[None], poly)[0] == pytest.approx(0.0, abs=1e-6)
    d = point_polyline_distance(np.array([q]), poly)[0]
    assert 0 <= d <= np.min(np.hypot(*(poly - np.array(q)).T)) + 1e-9


@settings(max_examples=80, deadline=None)
@given(grid_polylines, st.lists(st.tuples(grid, grid), min_size=1, max_size=5))
def test_agrees_with_shapely(points: list[tuple[float, float]], queries: list[tuple[float, float]]) -> None:
    """GEOS is the reference: the same length and the same distances within rounding."""
    poly = as_polyline(points)
    if polyline_length(poly) == 0.0:
        return  # GEOS refuses a line of one repeated point
    line = shapely.LineString(poly)
    assert polyline_length(poly) == pytest.approx(line.length, rel=1e-12, abs=1e-9)
    ours = point_polyline_distance(queries, poly)
    ref = shapely.distance(shapely.points(np.asarray(queries)), line)
    assert ours == pytest.approx(ref, rel=1e-9, abs=1e-7)
    assert np.array_equal(ours, segment_distances(queries, poly).min(axis=1))


def test_circle_length_approaches_its_circumference() -> None:
    a = np.linspace(0.0, 2 * math.pi, 721)
    circle = np.c_[500.0 * np.cos(a), 500.0 * np.sin(a)]
    assert polyline_length(circle) == pytest.approx(2 * math.pi * 500.0, rel=1e-5)
