"""The reference point M_d moving along a path (swarmbus.contract.reference): anchor, motion, waiting, the end,
re-anchoring on a new path, and the samples the report measures against. Pure geometry, no bus."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarmbus.contract.reference import ReferenceTrack, progress_speed, reference_points

LINE = [(0.0, 0.0), (100.0, 0.0), (200.0, 0.0)]


def test_m_d_starts_where_the_swarm_joins_the_path_and_moves_at_the_speed() -> None:
    track = ReferenceTrack(20.0)
    track.set_path(LINE, 30.0, 8.0)  # the swarm 8 um beside the path, 30 um along it
    st = track.step(30.0, 8.0, 0.0)
    assert (st.x_um, st.y_um, st.lead_um) == pytest.approx((30.0, 0.0, 0.0))
    assert (st.vx_um_s, st.vy_um_s) == pytest.approx((20.0, 0.0))  # the rate it will move at
    for _ in range(10):
        st = track.step(30.0, 8.0, 0.1)  # the swarm stands still: M_d runs ahead at 20 um/s
    assert st.x_um == pytest.approx(50.0) and st.lead_um == pytest.approx(20.0)
    assert st.vx_um_s == pytest.approx(20.0)


def test_m_d_turns_round_corners_by_arc_length() -> None:
    track = ReferenceTrack(10.0)
    track.set_path([(0.0, 0.0), (100.0, 0.0), (100.0, 100.0)], 0.0, 0.0)
    st = track.step(0.0, 0.0, 12.0)  # 120 um of arc: 20 um up the second segment
    assert (st.x_um, st.y_um) == pytest.approx((100.0, 20.0))
    assert (st.vx_um_s, st.vy_um_s) == pytest.approx((0.0, 10.0))


def test_m_d_never_runs_beyond_the_end_and_stops_there() -> None:
    track = ReferenceTrack(50.0)
    track.set_path(LINE, 0.0, 0.0)
    st = track.step(190.0, 0.0, 10.0)
    assert (st.x_um, st.y_um) == pytest.approx((200.0, 0.0))
    assert track.s_um == pytest.approx(200.0)
    st = track.step(190.0, 0.0, 0.1)
    assert (st.vx_um_s, st.vy_um_s) == (0.0, 0.0)


def test_m_d_waits_for_a_swarm_that_lags_more_than_the_bound_and_never_goes_back() -> None:
    track = ReferenceTrack(30.0, max_lag_um=40.0)
    track.set_path(LINE, 0.0, 0.0)
    for _ in range(50):
        st = track.step(0.0, 0.0, 0.1)  # a stalled swarm
    assert st.lead_um == pytest.approx(40.0) and st.x_um == pytest.approx(40.0)
    assert (st.vx_um_s, st.vy_um_s) == (0.0, 0.0)  # waiting: M_d' is zero
    st = track.step(60.0, 0.0, 0.1)  # the swarm overtakes M_d: M_d moves on at its speed, never back
    assert st.x_um == pytest.approx(43.0) and st.lead_um == pytest.approx(-17.0)


def test_a_replanned_path_nearly_the_same_keeps_m_d_in_place() -> None:
    track = ReferenceTrack(20.0)
    track.set_path(LINE, 0.0, 0.0)
    for k in range(1, 31):
        st = track.step(2.0 * k * 0.1, 0.0, 0.1)  # a slow swarm: M_d gets ahead
    before = (st.x_um, st.y_um)
    # replanning from the swarm's position: a new path starting at the swarm, 1 um off the old one
    track.set_path([(6.0, 1.0), (120.0, 1.0), (200.0, 1.0)], 6.0, 1.0)
    after = track.step(6.0, 1.0, 0.0)
    assert math.dist(before, (after.x_um, after.y_um)) < 1.5
    assert after.lead_um == pytest.approx(st.lead_um)


def test_the_same_points_again_change_nothing() -> None:
    track = ReferenceTrack(20.0)
    track.set_path(LINE, 0.0, 0.0)
    track.step(0.0, 0.0, 1.0)
    track.set_path(np.array(LINE), 0.0, 0.0)
    assert track.s_um == pytest.approx(20.0)


def test_a_closed_path_is_entered_at_its_start_and_followed_to_its_end() -> None:
    angles = np.linspace(-math.pi / 2, 1.5 * math.pi, 73)
    circle = np.stack([500 * np.cos(angles), 500 * np.sin(angles)], axis=1)  # starts and ends at (0, -500)
    track = ReferenceTrack(100.0)
    track.set_path(circle, -3.0, -498.0)  # a little behind the start, as detection noise puts it
    assert track.segment == 0 and track.s_um < 5.0
    xy = circle[0]
    for _ in range(400):  # the swarm rides on M_d all the way round
        st = track.step(float(xy[0]), float(xy[1]), 0.1)
        xy = (st.x_um, st.y_um)
    assert track.s_um == pytest.approx(track.length_um)
    assert track.segment == len(circle) - 2


def test_reference_points_caps_gaps_and_restarts_without_a_path() -> None:
    t = np.array([0.0, 0.1, 5.1, 5.2, 5.3])
    xy = np.zeros((5, 2))
    paths = [np.array(LINE), None]
    md, lead, _ = reference_points(t, xy, np.array([0, 0, 0, 1, 0]), paths, speed_um_s=10.0, max_lag_um=0.0)
    assert md[1, 0] == pytest.approx(1.0)
    assert md[2, 0] == pytest.approx(6.0)  # a 5 s gap counts as max_dt_s = 0.5 s
    assert np.isnan(md[3]).all()  # no path selected
    assert md[4, 0] == pytest.approx(0.0)  # anchored again at the swarm
    assert lead[2] == pytest.approx(6.0) and np.isnan(lead[3])


def test_progress_speed_counts_the_arc_gained_within_each_path() -> None:
    t = np.arange(6) * 1.0
    xy = np.array([(0.0, 5.0), (10.0, -5.0), (20.0, 5.0), (0.0, 0.0), (30.0, 0.0), (60.0, 0.0)])
    line, replanned = np.array(LINE), np.array([(0.0, 0.0), (300.0, 0.0)])
    idx = np.array([0, 0, 0, 1, 1, 1])
    _, _, s_swarm = reference_points(t, xy, idx, [line, replanned], speed_um_s=0.0, max_lag_um=0.0)
    # 10 um/s on the first path (the zig-zag beside it does not count), 30 um/s on the second; the interval
    # across the change of path is left out
    assert progress_speed(t, s_swarm, idx, [line, replanned]) == pytest.approx((20.0 + 60.0) / 4.0)


def test_a_swarm_ahead_of_m_d_stays_ahead_across_a_replan_without_a_jump() -> None:
    track = ReferenceTrack(10.0)
    track.set_path(LINE, 0.0, 0.0)
    for k in range(1, 11):
        st = track.step(4.0 * k, 0.0, 0.1)  # the swarm runs at 40 um/s, M_d at 10: the swarm gets ahead
    assert st.lead_um == pytest.approx(-30.0)
    before = (st.x_um, st.y_um)
    track.set_path([(40.0, 0.0), (200.0, 0.0)], 40.0, 0.0)  # replanned from the swarm
    after = track.step(40.0, 0.0, 0.0)
    assert (after.x_um, after.y_um) == pytest.approx(before)  # behind the new path's start, where it was
    assert after.lead_um == pytest.approx(-30.0)
    assert (after.vx_um_s, after.vy_um_s) == pytest.approx((10.0, 0.0))


def test_m_d_is_pulled_along_behind_a_swarm_that_runs_ahead_by_more_than_the_bound() -> None:
    track = ReferenceTrack(10.0, max_lag_um=30.0)
    track.set_path(LINE, 0.0, 0.0)
    for k in range(1, 21):
        st = track.step(5.0 * k, 0.0, 0.1)  # 50 um/s against M_d's 10 um/s
    assert st.lead_um == pytest.approx(-30.0)
    assert st.x_um == pytest.approx(70.0)
    assert st.vx_um_s == pytest.approx(50.0)  # M_d' is the pace it is pulled at
