"""Field math of the coil driver: magnitude, rotation axis and pitch, currents within limits."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.coil.field import (
    CONVENTIONS,
    currents_for_field,
    field_vector,
    limit_currents,
    rotation_axis,
)

angles = st.floats(-math.pi, math.pi, allow_nan=False)
pitches = st.floats(0.0, math.pi / 2 - 1e-3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(alpha=angles, gamma=pitches, B=st.floats(0.1, 30.0), f=st.floats(0.1, 50.0),
       conv=st.sampled_from(CONVENTIONS), sense=st.sampled_from([1, -1]))
def test_magnitude_is_the_set_value_at_every_phase(alpha: float, gamma: float, B: float, f: float, conv: str,
                                                    sense: int) -> None:
    t = np.linspace(0.0, 2.0 / f, 97)
    b = field_vector(t, alpha, gamma, B, f, conv, sense)
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), B, rtol=1e-9)


@settings(max_examples=200, deadline=None)
@given(alpha=angles, gamma=pitches, conv=st.sampled_from(CONVENTIONS), sense=st.sampled_from([1, -1]),
       t0=st.floats(0.0, 10.0))
def test_field_turns_about_the_documented_axis(alpha: float, gamma: float, conv: str, sense: int, t0: float) -> None:
    f = 10.0
    b0 = field_vector(t0, alpha, gamma, 10.0, f, conv, sense)
    b1 = field_vector(t0 + 0.25 / f, alpha, gamma, 10.0, f, conv, sense)
    axis = np.cross(b0, b1) / 100.0  # a quarter turn later: B0 x B1 = B^2 * axis
    np.testing.assert_allclose(axis, rotation_axis(alpha, gamma, conv, sense), atol=1e-9)
    assert abs(np.dot(b0, axis)) < 1e-9  # the field stays in the plane normal to the axis


@settings(max_examples=100, deadline=None)
@given(alpha=angles, gamma=pitches)
def test_pitched_axis_follows_alpha_and_gamma(alpha: float, gamma: float) -> None:
    n = rotation_axis(alpha, gamma, "pitched")
    assert math.isclose(math.atan2(math.hypot(n[0], n[1]), n[2]), gamma, abs_tol=1e-9)  # plane tilted by gamma
    if gamma > 1e-3:  # the axis leans away from alpha_d, i.e. the plane rises towards alpha_d
        assert abs(math.remainder(math.atan2(-n[1], -n[0]) - alpha, 2 * math.pi)) < 1e-6
    b = field_vector(np.linspace(0, 0.1, 200), alpha, gamma, 10.0, 10.0, "pitched")
    top = b[np.argmax(b[:, 2])]  # the field points highest when it points along alpha_d
    assert math.isclose(top[2], 10.0 * math.sin(gamma), abs_tol=0.02)
    if gamma > 0.05:
        assert abs(math.remainder(math.atan2(top[1], top[0]) - alpha, 2 * math.pi)) < 0.05


def test_rolling_and_helical_axes() -> None:
    alpha, gamma = 0.7, 0.3
    d = np.array([math.cos(alpha), math.sin(alpha), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(rotation_axis(alpha, 0.0, "rolling"), np.cross(z, d), atol=1e-12)
    np.testing.assert_allclose(rotation_axis(alpha, gamma, "helical"),
                               [math.cos(gamma) * d[0], math.cos(gamma) * d[1], math.sin(gamma)], atol=1e-12)
    assert math.isclose(math.asin(rotation_axis(alpha, gamma, "rolling")[2]), gamma)


def test_zero_pitch_turns_in_the_arena_plane() -> None:
    b = field_vector(np.linspace(0, 1, 50), 1.1, 0.0, 10.0, 10.0, "pitched")
    assert np.max(np.abs(b[:, 2])) < 1e-12


def test_currents_follow_coil_constants() -> None:
    np.testing.assert_allclose(currents_for_field(np.array([10.0, -4.0, 2.0]), [2.0, 4.0, 0.5]), [5.0, -1.0, 4.0])


vec = st.lists(st.floats(-50, 50), min_size=3, max_size=3).map(np.array)


@settings(max_examples=300, deadline=None)
@given(target=vec, prev_frac=st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(np.array),
       dt=st.floats(0.0, 0.1), max_a=st.lists(st.floats(0.5, 20), min_size=3, max_size=3),
       slew=st.lists(st.floats(1.0, 5000.0), min_size=3, max_size=3))
def test_currents_respect_current_and_slew_limits(target: np.ndarray, prev_frac: np.ndarray, dt: float,
                                                  max_a: list[float], slew: list[float]) -> None:
    prev = prev_frac * np.array(max_a)
    out, limited = limit_currents(target, prev, dt, max_a, slew)
    assert np.all(np.abs(out) <= np.array(max_a) * (1 + 1e-9))
    assert np.all(np.abs(out - prev) <= np.array(slew) * dt * (1 + 1e-9) + 1e-12)
    if not limited:
        np.testing.assert_allclose(out, target)


def test_current_limit_keeps_the_field_direction() -> None:
    out, limited = limit_currents(np.array([20.0, 10.0, 0.0]), np.array([16.0, 8.0, 0.0]), 1.0, [8, 8, 8], [1e6] * 3)
    np.testing.assert_allclose(out, [8.0, 4.0, 0.0])
    assert limited == ["current limit"]
