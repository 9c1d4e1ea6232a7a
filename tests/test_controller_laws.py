"""The control laws against hand-computed values, their sign conventions and the reaching law's Lyapunov property."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.controllers import laws
from swarmbus_plugins.controllers.follower import PathFollower, Pid, Shaping, SlidingMode

finite = st.floats(allow_nan=False, allow_infinity=False)


def test_sm_control_hand_computed() -> None:
    # s = 10 + 0.5 * 5 = 12.5; u = (-3 * sgn(12.5) - 1 * 0.5 * 5 - (1 + 0.5) * 10) / 2 = -10.25
    u, s = laws.sm_control(10.0, 5.0, c_m=2.0, c_i=0.5, eps=3.0, k=1.0)
    assert s == pytest.approx(12.5)
    assert u == pytest.approx(-10.25)
    # boundary layer 25: sat(12.5 / 25) = 0.5, u = (-1.5 - 2.5 - 15) / 2 = -9.5
    u, _ = laws.sm_control(10.0, 5.0, c_m=2.0, c_i=0.5, eps=3.0, k=1.0, phi=25.0)
    assert u == pytest.approx(-9.5)
    # on the surface (s = 0) the switching term vanishes: e = -2.5, I = 5 -> u = (0 - 2.5 + 3.75) / 2
    u, s = laws.sm_control(-2.5, 5.0, c_m=2.0, c_i=0.5, eps=3.0, k=1.0)
    assert s == 0.0
    assert u == pytest.approx(0.625)


def test_pid_control_hand_computed() -> None:
    assert laws.pid_control(10.0, 5.0, -2.0, kp=1.0, ki=0.2, kd=0.5) == pytest.approx(-10.0)


def test_sign_and_sat() -> None:
    assert [laws.sgn(x) for x in (-3.0, 0.0, 2.0)] == [-1.0, 0.0, 1.0]
    assert laws.switching(0.5, 0.0) == 1.0
    assert laws.switching(0.5, 2.0) == 0.25
    assert laws.switching(-9.0, 2.0) == -1.0


def _sm_follower(**shaping: float) -> PathFollower:
    values = {"e_far_um": 150.0, "e_on_um": 1.0, "c_d": 0.02, "c_v": 0.01, "gamma_m_rad": 1.0, "gamma_min_rad": 0.2}
    sh = Shaping(**{**values, **shaping})
    follower = PathFollower(SlidingMode(c_m=2.0, c_i=0.5, eps=3.0, k=1.0, phi=0.0), sh)
    follower.set_path([(0.0, 0.0), (100.0, 0.0), (200.0, 0.0)])
    return follower


def test_case_two_hand_computed() -> None:
    out = _sm_follower().step(50.0, 20.0, 0)
    # e = 20 (left), I = 0: u = (-3 - 1.5 * 20) / 2 = -16.5; alpha_c = 0.02 * u; gamma = 1 - 0.01 * 16.5
    assert (out.case, out.segment, out.enabled) == (2, 0, True)
    assert out.e_um == pytest.approx(20.0)
    assert out.s == pytest.approx(20.0)
    assert out.u == pytest.approx(-16.5)
    assert out.alpha_d_rad == pytest.approx(-0.33)
    assert out.gamma_v_rad == pytest.approx(0.835)


def test_case_one_turns_perpendicular_toward_the_segment_at_full_pitch() -> None:
    left = _sm_follower().step(50.0, 200.0, 0)
    right = _sm_follower().step(50.0, -200.0, 0)
    assert left.case == right.case == 1
    assert left.alpha_d_rad == pytest.approx(-math.pi / 2)
    assert right.alpha_d_rad == pytest.approx(math.pi / 2)
    assert left.gamma_v_rad == right.gamma_v_rad == 1.0


def test_case_three_follows_the_segment() -> None:
    out = _sm_follower().step(50.0, 0.5, 0)
    assert out.case == 3
    assert out.alpha_d_rad == 0.0
    assert out.gamma_v_rad == pytest.approx(1.0 - 0.01 * abs(out.u))


def test_case_thresholds_are_parameters() -> None:
    assert _sm_follower(e_far_um=10.0).step(50.0, 20.0, 0).case == 1
    assert _sm_follower(e_on_um=30.0).step(50.0, 20.0, 0).case == 3


def test_pitch_laws() -> None:
    assert laws.pitch(2, -16.5, 0.01, 1.0, 0.2, "slow_on_error") == pytest.approx(0.835)
    assert laws.pitch(2, -16.5, 0.01, 1.0, 0.2, "paper") == pytest.approx(0.2)  # 0.165 floored at 0.2
    assert laws.pitch(2, -50.0, 0.01, 1.0, 0.2, "paper") == pytest.approx(0.5)
    assert laws.pitch(2, -500.0, 0.01, 1.0, 0.2, "paper") == 1.0  # s(c_v u, gamma_m) picks gamma_m
    assert laws.pitch(2, -500.0, 0.01, 1.0, 0.2, "slow_on_error") == 0.2
    assert laws.pitch(1, 0.0, 0.01, 1.0, 0.2, "paper") == 1.0


@settings(max_examples=200, deadline=None)
@given(x0=st.floats(-1e3, 1e3), y0=st.floats(-1e3, 1e3), angle=st.floats(-math.pi, math.pi),
       length=st.floats(10.0, 500.0), along=st.floats(0.0, 1.0), e=st.floats(-140.0, 140.0),
       law=st.sampled_from(["sm", "pid"]))
def test_a_swarm_beside_the_segment_is_steered_toward_it_and_forward(x0: float, y0: float, angle: float,
                                                                     length: float, along: float, e: float,
                                                                     law: str) -> None:
    tx, ty = math.cos(angle), math.sin(angle)
    p0, p1 = (x0, y0), (x0 + length * tx, y0 + length * ty)
    # a point at signed distance e to the left of the direction p0 -> p1
    x = x0 + along * 0.9 * length * tx - e * ty
    y = y0 + along * 0.9 * length * ty + e * tx
    chosen = SlidingMode(c_m=1.0, c_i=0.2, eps=5.0, k=1.0, phi=5.0) if law == "sm" else Pid(1.0, 0.1, 0.5)
    follower = PathFollower(chosen, Shaping(lambda_um=0.0, e_on_um=1.0, e_far_um=150.0))
    follower.set_path([p0, p1])
    out = follower.step(x, y, 0)
    vx, vy = math.cos(out.alpha_d_rad), math.sin(out.alpha_d_rad)
    lateral = -ty * vx + tx * vy  # velocity component along the left normal
    forward = tx * vx + ty * vy
    assert out.e_um == pytest.approx(e, abs=1e-6)
    if abs(e) > 1.0 + 1e-6:
        assert lateral * e < 0, "a swarm left of the segment must be steered right, and vice versa"
    assert forward >= -1e-9, "the swarm never turns backward along the segment"


@settings(max_examples=300, deadline=None)
@given(s=st.floats(-1e4, 1e4), eps=st.floats(0.0, 100.0), k=st.floats(0.0, 20.0), phi=st.floats(0.01, 100.0),
       frac=st.floats(0.0, 1.0))
def test_reaching_law_never_increases_v_within_the_step_bound(s: float, eps: float, k: float, phi: float,
                                                              frac: float) -> None:
    dt = frac * min(laws.max_step_s(eps, k, phi), 10.0)
    s_next = laws.reaching_step(s, dt, eps, k, phi)
    assert s_next**2 / 2 <= s**2 / 2 * (1 + 1e-12) + 1e-12


@settings(max_examples=300, deadline=None)
@given(s=st.floats(-1e4, 1e4), eps=st.floats(0.0, 100.0), k=st.floats(0.01, 20.0), frac=st.floats(0.0, 0.999))
def test_pure_sign_law_never_increases_v_outside_the_chatter_band(s: float, eps: float, k: float,
                                                                 frac: float) -> None:
    dt = frac * laws.max_step_s(eps, k, 0.0)
    if abs(s) < laws.chatter_band(dt, eps, k):
        return
    assert laws.reaching_step(s, dt, eps, k) ** 2 <= s**2 * (1 + 1e-12) + 1e-12


def test_step_bound_is_tight() -> None:
    # eps = k = phi = 1: bound 1 s; at 1.5 s the boundary-layer law overshoots and V grows
    assert laws.max_step_s(1.0, 1.0, 1.0) == pytest.approx(1.0)
    assert abs(laws.reaching_step(0.5, 1.5, 1.0, 1.0, 1.0)) > 0.5
    assert abs(laws.reaching_step(0.5, 1.0, 1.0, 1.0, 1.0)) <= 0.5


@pytest.mark.parametrize("phi", [0.0, 4.0])
def test_follower_realises_the_reaching_law_on_the_model_plant(phi: float) -> None:
    """On e' = c_m u, the follower's s follows the discrete reaching law exactly and V never increases."""
    c_m, c_i, eps, k, dt = 2.0, 0.5, 3.0, 1.0, 0.1
    sh = Shaping(e_far_um=1e9, e_on_um=0.0, integral_limit_um_s=1e9, switch_on_pass=False)
    follower = PathFollower(SlidingMode(c_m=c_m, c_i=c_i, eps=eps, k=k, phi=phi), sh)
    follower.set_path([(0.0, 0.0), (1e6, 0.0)])
    x, y = 0.0, 40.0
    prev_s = None
    for step in range(200):
        out = follower.step(x, y, step * 100_000_000)
        if prev_s is not None:
            assert out.s == pytest.approx(laws.reaching_step(prev_s, dt, eps, k, phi), abs=1e-9)
            if abs(prev_s) >= laws.chatter_band(dt, eps, k) or phi > 0:
                assert abs(out.s) <= abs(prev_s) + 1e-12
        prev_s = out.s
        x, y = x + 1.0, y + dt * c_m * out.u
    assert abs(prev_s) <= laws.chatter_band(dt, eps, k) + 1e-9


def test_wrap_angle() -> None:
    assert laws.wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert laws.wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert laws.wrap_angle(0.25) == pytest.approx(0.25)


@pytest.mark.parametrize("e", [-40.0, -3.0, 0.0, 2.0, 25.0])
def test_the_vector_law_on_a_one_axis_error_is_the_scalar_law(e: float) -> None:
    """The reference-point reading's vector sliding mode reduces to eq. 13 when e lies along one axis."""
    import numpy as np

    u_vec, s_vec = laws.sm_control_vector(np.array([e, 0.0]), np.array([2.0 * e, 0.0]), 1.5, 0.2, 5.0, 1.0, 10.0)
    u, s = laws.sm_control(e, 2.0 * e, 1.5, 0.2, 5.0, 1.0, 10.0)
    assert u_vec == pytest.approx([u, 0.0]) and s_vec == pytest.approx([s, 0.0])


def test_the_vector_law_is_the_same_in_any_frame() -> None:
    import numpy as np

    rot = np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]])
    e, integral = np.array([30.0, -12.0]), np.array([40.0, 5.0])
    for phi in (0.0, 8.0, 100.0):
        u, _ = laws.sm_control_vector(e, integral, 1.0, 0.2, 5.0, 1.0, phi)
        u_rot, _ = laws.sm_control_vector(rot @ e, rot @ integral, 1.0, 0.2, 5.0, 1.0, phi)
        assert u_rot == pytest.approx(rot @ u)
