"""Path iteration (eq. 7), taking up new paths, integration over stamps, and the ``sm``/``pid`` node wrappers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from swarmbus_plugins.controllers.follower import PathFollower, Pid, Shaping, SlidingMode
from swarmbus_plugins.controllers.nodes import PIDController, SMController
from swarmbus_plugins.paths.fixed import FixedPath, circle

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.geometry import locate_segment, point_polyline_distance
from swarmbus.contract.messages import SelectedPath, Swarm
from swarmbus.contract.testing import make_plugin

LINE = [(0.0, 0.0), (100.0, 0.0), (200.0, 0.0)]


def _follower(**shaping: object) -> PathFollower:
    f = PathFollower(SlidingMode(), Shaping(**shaping))
    f.set_path(LINE)
    return f


def test_segment_switches_within_lambda_of_the_end_point() -> None:
    f = _follower(switch_on_pass=False)
    assert f.step(94.0, 3.0, 0).segment == 0  # 6.7 um from P1: stays
    assert f.step(95.5, 0.0, 1).segment == 1  # 4.5 um < lambda = 5 um: next segment
    f = _follower(switch_on_pass=False, lambda_um=10.0)
    assert f.step(94.0, 3.0, 0).segment == 1


def test_switch_on_pass_moves_on_after_missing_the_lambda_disc() -> None:
    assert _follower(switch_on_pass=False).step(101.0, 10.0, 0).segment == 0
    assert _follower(switch_on_pass=True).step(101.0, 10.0, 0).segment == 1


def test_the_end_of_the_path_switches_the_field_off() -> None:
    out = _follower().step(198.0, 1.0, 0)
    assert not out.enabled
    assert out.gamma_v_rad == 0.0


def test_locate_picks_the_nearest_segment_and_the_earlier_of_ties() -> None:
    pts = circle((0.0, 0.0), 100.0, 8)
    assert locate_segment(pts, 100.0, 0.0) == 0  # the closed circle's start: segments 0 and 7 tie
    assert locate_segment(pts, 0.0, -110.0) == 5
    assert point_polyline_distance([(0.0, 0.0)], pts)[0] == pytest.approx(100.0 * math.cos(math.pi / 8))


@pytest.mark.parametrize("dx", [-8.0, -3.0, 0.0, 3.0])
def test_a_swarm_seen_just_off_the_start_of_a_closed_path_starts_at_its_beginning(dx: float) -> None:
    pts = circle((0.0, 0.0), 500.0, 72, start_rad=-math.pi / 2)  # starts and ends at (0, -500)
    f = PathFollower(SlidingMode(), Shaping())
    f.set_path(pts, dx, -500.0 + 2.0)  # detection noise: a little behind the start, i.e. on the last segment
    assert f.segment == 0
    assert f.step(dx, -498.0, 0).enabled
    assert locate_segment(pts, -8.0, -498.0) == len(pts) - 2  # without the tolerance: the end of the path


def test_a_new_path_is_entered_where_the_swarm_is_without_a_jump() -> None:
    old = circle((0.0, 0.0), 500.0, 72)
    new = circle((0.0, 0.0), 500.0, 100)  # the same circle, replanned with other key points
    a = math.radians(152.0)
    x, y = 510.0 * math.cos(a), 510.0 * math.sin(a)
    f = PathFollower(SlidingMode(), Shaping())
    f.set_path(old, x, y)
    assert f.segment == 30  # 152 deg at 5 deg per segment, not segment 0
    before = f.step(x, y, 0)
    f.set_path(new, x, y)
    assert f.segment == 42  # 152 deg at 3.6 deg per segment
    after = f.step(x, y, 100_000_000)
    assert abs(before.alpha_d_rad - after.alpha_d_rad) < 0.05
    assert abs(before.e_um - after.e_um) < 2.0


def test_the_same_path_again_keeps_the_segment() -> None:
    two_laps = np.concatenate([circle((0.0, 0.0), 500.0, 72), circle((0.0, 0.0), 500.0, 72)[1:]])
    f = PathFollower(SlidingMode(), Shaping())
    f.set_path(two_laps, 500.0, 0.0)
    f.segment = 80  # on the second lap
    f.set_path(two_laps.copy(), 500.0 * math.cos(0.7), 500.0 * math.sin(0.7))
    assert f.segment == 80


def test_integral_follows_message_stamps_not_calls() -> None:
    f = PathFollower(Pid(kp=0.0, ki=1.0, kd=0.0), Shaping(e_on_um=0.0, e_far_um=1e9, integral_limit_um_s=1e9))
    f.set_path([(0.0, 0.0), (1e5, 0.0)])
    f.step(0.0, 10.0, 0)
    f.step(1.0, 10.0, 250_000_000)  # 0.25 s of e = 10
    out = f.step(2.0, 10.0, 750_000_000)  # 0.5 s more
    assert out.u == pytest.approx(-7.5)
    assert f.step(3.0, 10.0, 750_000_000).u == pytest.approx(-7.5)  # a repeated stamp integrates nothing


def test_anti_windup_clamps_the_integral_and_freezes_it_in_case_one() -> None:
    f = PathFollower(Pid(kp=0.0, ki=1.0, kd=0.0), Shaping(e_on_um=0.0, e_far_um=50.0, integral_limit_um_s=20.0,
                                                           max_dt_s=10.0))
    f.set_path([(0.0, 0.0), (1e5, 0.0)])
    f.step(0.0, 10.0, 0)
    assert f.step(1.0, 10.0, 5_000_000_000).u == pytest.approx(-20.0)
    f.step(2.0, 100.0, 6_000_000_000)
    assert f.step(3.0, 100.0, 7_000_000_000).case == 1
    assert f.integral == pytest.approx(20.0)


def _swarm(t_s: float, x: float, y: float, lost: bool = False) -> Swarm:
    """A detected swarm as the detector node publishes it (id detector/N, N = tenths of a second + 1)."""
    return Swarm(stamp_ns=int(t_s * 1e9), x_um=x, y_um=y, length_um=200.0, confidence=1.0, lost=lost,
                 source="detector", seq=round(t_s * 10) + 1)


def _path(points: list[tuple[float, float]], target_id: int = 0) -> SelectedPath:
    return SelectedPath(stamp_ns=0, target_id=target_id, points_um=points, length_um=0.0, source="selector", seq=1)


@pytest.mark.parametrize("cls", [SMController, PIDController])
def test_node_publishes_one_command_per_swarm_message_with_internals(cls: type) -> None:
    plugin, node = make_plugin(cls)
    plugin.on_message("swarm", _swarm(0.0, 50.0, 20.0))
    first = node.last("command")
    assert not first.enabled  # no path yet
    plugin.on_message("path", _path(LINE))
    plugin.on_message("swarm", _swarm(0.1, 50.0, 20.0))
    plugin.on_message("swarm", _swarm(0.2, 51.0, 19.0))
    cmds = [m for t, m in node.published if t == "command"]
    assert len(cmds) == 3
    cmd = cmds[-1]
    assert cmd.enabled and cmd.case == 2 and cmd.segment == 0
    assert cmd.stamp_ns == 200_000_000
    assert cmd.e_um == pytest.approx(19.0)
    assert cmd.u < 0 and cmd.alpha_d_rad < 0  # left of the path: steered right
    assert cmd.s != 0.0
    assert cmd.parents == ["detector/3", "selector/1"]  # the swarm it answers and the path it follows
    assert first.parents == ["detector/1"]  # no path yet: the swarm alone


@pytest.mark.parametrize("cls", [SMController, PIDController])
def test_node_disables_the_field_without_a_path_or_swarm(cls: type) -> None:
    plugin, node = make_plugin(cls)
    plugin.on_message("path", _path(LINE))
    plugin.on_message("swarm", _swarm(0.0, 50.0, 20.0, lost=True))
    assert not node.last("command").enabled
    plugin.on_message("path", _path([], target_id=-1))
    plugin.on_message("swarm", _swarm(0.1, 50.0, 20.0))
    assert not node.last("command").enabled
    plugin.on_message("path", _path(LINE))
    plugin.on_message("swarm", _swarm(0.2, 50.0, 20.0))
    assert node.last("command").enabled


def test_params_are_validated() -> None:
    with pytest.raises(SwarmbusError, match="pitch_law"):
        make_plugin(SMController, {"pitch_law": "fast"})
    with pytest.raises(SwarmbusError, match="kp"):
        make_plugin(PIDController, {"kp": -1.0})


def test_fixed_path_circle_square_points_and_laps() -> None:
    plugin, node = make_plugin(FixedPath, {"centre_um": [1000.0, 1500.0], "radius_um": 400.0, "n_points": 36,
                                           "laps": 2})
    plugin.on_tick(5)
    path = node.last("path")
    pts = np.asarray(path.points_um)
    assert len(pts) == 2 * 36 + 1 and path.stamp_ns == 5
    assert np.allclose(np.hypot(pts[:, 0] - 1000.0, pts[:, 1] - 1500.0), 400.0)
    assert np.allclose(pts[0], [1000.0, 1100.0])  # start_deg = -90: the bottom of the circle
    assert path.length_um == pytest.approx(2 * 36 * 2 * 400.0 * math.sin(math.pi / 36))
    plugin, node = make_plugin(FixedPath, {"shape": "square", "centre_um": [0.0, 0.0], "side_um": 100.0})
    plugin.on_tick(0)
    assert node.last("path").points_um[:2] == [(-50.0, -50.0), (50.0, -50.0)]
    plugin, node = make_plugin(FixedPath, {"shape": "points", "points_um": [[0.0, 0.0], [10.0, 0.0]]})
    plugin.on_tick(0)
    assert node.last("path").length_um == pytest.approx(10.0)
    with pytest.raises(SwarmbusError, match="points_um"):
        make_plugin(FixedPath, {"shape": "points", "points_um": [[0.0, 0.0]]})


# --- the reference-point reading (docs/twin.md section 7) ------------------------------------------------
def _reference_follower(law: object = None, **shaping: object) -> PathFollower:
    sh = Shaping(error_reading="reference_point", **shaping)  # type: ignore[arg-type]
    f = PathFollower(law or SlidingMode(), sh)  # type: ignore[arg-type]
    f.set_path(LINE, 0.0, 0.0)
    return f


def test_the_default_reading_is_cross_track_and_its_commands_carry_no_reference_fields() -> None:
    from swarmbus_plugins.controllers.nodes import command_of

    from swarmbus.contract.messages import encode

    f = _follower()
    out = f.step(10.0, 4.0, 0)
    assert out.e_um == pytest.approx(4.0) and out.e_along_um is None
    wire = encode(command_of(5, out)).decode()
    for key in ("e_along_um", "e_cross_um", "ref_x_um", "ref_y_um"):
        assert key not in wire
    # the same keys, in the same order, as a command had before the option existed
    assert wire.startswith('{"stamp_ns":5,"source":"","seq":0,"parents":[],"wall_ns":0,"alpha_d_rad":')
    assert wire.endswith(f'"case":{out.case},"segment":0,"enabled":true}}')


@pytest.mark.parametrize("law", [SlidingMode(), Pid()])
def test_reference_point_error_is_the_distance_to_a_point_moving_ahead(law: object) -> None:
    f = _reference_follower(law, reference_speed_um_s=20.0)
    f.step(0.0, 0.0, 0)
    out = f.step(0.0, 0.0, 1_000_000_000 // 2)  # the swarm has not moved; M_d is 10 um ahead
    assert out.ref_x_um == pytest.approx(10.0) and out.ref_y_um == pytest.approx(0.0)
    assert out.e_um == pytest.approx(10.0) and out.e_along_um == pytest.approx(10.0)
    assert out.e_cross_um == pytest.approx(0.0)
    assert out.alpha_d_rad == pytest.approx(0.0)  # straight on toward M_d
    assert out.u < 0  # u acts to reduce e


def test_the_derivative_of_m_d_enters_the_law_as_eq_8_says() -> None:
    """On M_d with no error the desired velocity is M_d' alone: the pitch gives the reference speed."""
    f = _reference_follower(reference_speed_um_s=30.0, speed_per_rad_um_s=50.0, gamma_min_rad=0.0)
    out = f.step(0.0, 0.0, 0)
    assert out.e_um == pytest.approx(0.0)
    assert out.gamma_v_rad == pytest.approx(30.0 / 50.0)
    slow = _reference_follower(reference_speed_um_s=10.0, speed_per_rad_um_s=50.0, gamma_min_rad=0.0)
    assert slow.step(0.0, 0.0, 0).gamma_v_rad == pytest.approx(0.2)
    # a lag adds c_m u along e: faster than the reference
    f.step(0.0, 0.0, 500_000_000)
    assert f.step(0.0, 0.0, 1_000_000_000).gamma_v_rad > 0.6


def test_reference_point_steers_from_the_swarm_toward_m_d() -> None:
    left = PathFollower(SlidingMode(), Shaping(error_reading="reference_point", reference_speed_um_s=0.0))
    left.set_path([(0.0, 0.0), (200.0, 0.0)], 50.0, 0.0)
    left.step(50.0, 0.0, 0)  # M_d stays where the swarm joined: (50, 0)
    out = left.step(40.0, 20.0, 100_000_000)  # behind and left of M_d: steer right and forward
    assert out.ref_x_um == pytest.approx(50.0)
    assert -math.pi / 2 < out.alpha_d_rad < 0
    assert out.alpha_d_rad == pytest.approx(math.atan2(-20.0, 10.0), abs=1e-9)  # pure P part: toward M_d
    assert out.e_cross_um == pytest.approx(20.0) and out.e_along_um == pytest.approx(10.0)


def test_a_swarm_ahead_of_m_d_slows_down_and_never_turns_back() -> None:
    f = _reference_follower(reference_speed_um_s=5.0)
    f.step(0.0, 0.0, 0)
    out = f.step(60.0, 0.0, 100_000_000)  # far ahead of M_d
    assert out.e_along_um < -50
    assert out.alpha_d_rad == pytest.approx(0.0)
    assert out.gamma_v_rad == pytest.approx(Shaping().gamma_min_rad)


@pytest.mark.parametrize(("law", "tau_s"), [(SlidingMode(c_i=0.2, k=1.0, eps=5.0, phi=20.0), 0.0),
                                             (Pid(1.0, 0.1, 0.5), 0.2)])
def test_reference_point_on_the_closed_loop_tracks_the_path_and_finishes(law: object, tau_s: float) -> None:
    from swarmbus_plugins.controllers import loop
    from swarmbus_plugins.paths.fixed import circle

    pts = circle((1500.0, 1500.0), 500.0, 72, start_rad=-math.pi / 2)
    sh = Shaping(error_reading="reference_point", reference_speed_um_s=30.0)
    res = loop.run(law, sh, pts, seed=3, duration_s=200.0, rig=loop.Rig(detect_noise_um=3.0, latency_s=0.15),
                   derivative_tau_s=tau_s, keep_commands=True)  # type: ignore[arg-type]
    assert res.finished
    lap_s = 2 * math.pi * 500.0 / 30.0  # M_d sets the pace: the lap takes about length / reference speed
    assert lap_s * 0.95 < res.finish_s < lap_s * 1.1  # 104.5 s against 104.7 s at seed 3
    assert res.mean_error_um < 6.0  # SM 1.9 um, PID 2.1 um (the cross-track reading, SM: 1.7 um)
    lags = np.array([c.e_along_um for c in res.commands if c.enabled])
    assert np.median(np.abs(lags)) < 10.0  # 2.7 um, 2.5 um
