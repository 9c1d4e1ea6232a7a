"""The path follower: path iteration (eq. 7), a control law on the error e, direction and pitch.

The error has two readings (``Shaping.error_reading``): ``cross_track``, the signed distance to the current
segment, and ``reference_point``, the vector M - M_d to a desired point M_d moving along the path
(:class:`swarmbus.contract.reference.ReferenceTrack`), whose derivative enters the law as eq. 8 says.

:class:`PathFollower` holds the only state a controller node keeps (current path and segment, the error's
integral and derivative filter, the last stamp); it is driven by message stamps, never by wall time. The
control law is pluggable (:class:`SlidingMode` or :class:`Pid`); everything around it is shared so that a
comparison of the two differs in the law alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from swarmbus_plugins.controllers import geometry, laws

from swarmbus.contract.geometry import distinct_points, locate_segment
from swarmbus.contract.params import param
from swarmbus.contract.reference import ReferenceTrack

ERROR_READINGS = ("cross_track", "reference_point")


@dataclass(frozen=True)
class Shaping:
    """The parameters shared by every law: path iteration, cases, saturations and the pitch law.

    Declared once with their docs and bounds: the controller nodes' params extend this class, so a profile's
    keys, ``swarmbus plugins`` and the follower all read the same fields.
    """

    lambda_um: float = param(5.0, "eq. 7: switch to the next segment within this distance of its end point (um)",
                             ge=0.0)
    switch_on_pass: bool = param(True, "also switch once the swarm's projection has passed the segment's end")
    locate_tol_um: float = param(20.0, "a new path is entered at the earliest segment at most this farther from "
                                 "the swarm than the nearest one (um)", ge=0.0)
    e_far_um: float = param(150.0, "Case I (alpha_c = pi/2 toward the segment) when |e| exceeds this (um)", ge=0.0)
    e_on_um: float = param(1.0, "Case III (alpha_c = 0, on the segment) when |e| is at most this (um)", ge=0.0)
    c_d: float = param(0.02, "eq. 17: compensation angle per unit of u, alpha_c = c_d * u (rad)", ge=0.0)
    alpha_c_max_rad: float = param(math.pi / 2, "limit of |alpha_c| in Case II (rad)", ge=0.0, le=math.pi / 2)
    c_v: float = param(0.005, "eq. 20: pitch change per unit of |u| (rad)", ge=0.0)
    gamma_m_rad: float = param(1.0, "eq. 20: largest pitch at which the swarm stays stable (rad)", ge=0.0,
                               le=math.pi / 2)
    gamma_min_rad: float = param(0.2, "smallest commanded pitch while following, keeps the swarm moving (rad)",
                                 ge=0.0, le=math.pi / 2)
    pitch_law: str = param("slow_on_error", "reading of eq. 20: slow_on_error (min(gamma_m - c_v|u|, gamma_m)) or "
                           "paper (min(c_v|u|, gamma_m))", choices=("slow_on_error", "paper"))
    integral_limit_um_s: float = param(200.0, "anti-windup: clamp of |integral(e dt)| (um s)", ge=0.0)
    max_dt_s: float = param(0.5, "longest stamp interval integrated at once (s); longer gaps are capped", ge=0.0)
    error_reading: str = param("cross_track", "what the law's e is: cross_track (signed distance to the current "
                               "segment) or reference_point (the vector to a point M_d moving along the path at "
                               "reference_speed_um_s, docs/twin.md section 7)", choices=ERROR_READINGS)
    reference_speed_um_s: float = param(30.0, "reference_point: speed of M_d along the path (um/s)", ge=0.0)
    reference_max_lag_um: float = param(100.0, "reference_point: M_d waits while it leads the swarm by this much "
                                        "arc length (um); 0 = never waits", ge=0.0)
    speed_per_rad_um_s: float = param(50.0, "reference_point: the swarm's speed per radian of pitch, which turns "
                                      "the desired speed |M_d' + c_m u| into gamma_v (um/s per rad)", ge=1e-9)


@dataclass(frozen=True)
class Output:
    """One command's worth of values."""

    alpha_d_rad: float
    gamma_v_rad: float
    e_um: float
    s: float
    u: float
    case: int
    segment: int
    enabled: bool
    #: The reference-point reading only (None in the cross-track reading): the arc length by which the swarm
    #: lags M_d (um, negative when ahead), the signed cross-track distance to the current segment (um), M_d (um).
    e_along_um: float | None = None
    e_cross_um: float | None = None
    ref_x_um: float | None = None
    ref_y_um: float | None = None


class Law(Protocol):
    """A control law on the error; ``integral`` is kept (with anti-windup) by the follower."""

    def control(self, e: float, integral: float, derivative: float) -> tuple[float, float]:
        """The control signal u and the surface value s (for PID: the weighted error it acts on)."""
        ...

    def control_vector(self, e: np.ndarray, integral: np.ndarray,
                       derivative: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The same law on a vector error e = M - M_d: vector u and vector s."""
        ...

    @property
    def plant_gain(self) -> float:
        """c_m of eq. 8: the swarm velocity (um/s) per unit of u."""
        ...


@dataclass(frozen=True)
class SlidingMode:
    """The sliding-mode module of eq. 13 (``phi`` > 0: boundary layer sat(s/phi) instead of sgn)."""

    c_m: float = 1.0
    c_i: float = 0.2
    eps: float = 5.0
    k: float = 1.0
    phi: float = 5.0

    def control(self, e: float, integral: float, derivative: float) -> tuple[float, float]:
        return laws.sm_control(e, integral, self.c_m, self.c_i, self.eps, self.k, self.phi)

    def control_vector(self, e: np.ndarray, integral: np.ndarray,
                       derivative: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return laws.sm_control_vector(e, integral, self.c_m, self.c_i, self.eps, self.k, self.phi)

    @property
    def plant_gain(self) -> float:
        return self.c_m


@dataclass(frozen=True)
class Pid:
    """The PID baseline; s reports kp*e + ki*integral + kd*e', the quantity the law drives to zero."""

    kp: float = 1.0
    ki: float = 0.1
    kd: float = 0.5

    def control(self, e: float, integral: float, derivative: float) -> tuple[float, float]:
        u = laws.pid_control(e, integral, derivative, self.kp, self.ki, self.kd)
        return u, -u

    def control_vector(self, e: np.ndarray, integral: np.ndarray,
                       derivative: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u = laws.pid_control(e, integral, derivative, self.kp, self.ki, self.kd)
        return u, -u

    @property
    def plant_gain(self) -> float:
        """PID has no c_m: its u is read as a velocity (um/s) in the reference-point reading."""
        return 1.0


class PathFollower:
    """Follows a key-point path with a control law; feed it every swarm position with its stamp."""

    def __init__(self, law: Law, shaping: Shaping, derivative_tau_s: float = 0.0) -> None:
        self.law = law
        self.shaping = shaping
        self.derivative_tau_s = derivative_tau_s
        self.points = np.zeros((0, 2))
        self.segment = 0
        self.integral = 0.0
        self.derivative = 0.0
        self._last_e: float | None = None
        self._last_stamp_ns: int | None = None
        self.reference: ReferenceTrack | None = None
        if shaping.error_reading == "reference_point":
            self.reference = ReferenceTrack(shaping.reference_speed_um_s, shaping.reference_max_lag_um,
                                            shaping.locate_tol_um)
        self._vector_state()

    def _vector_state(self) -> None:
        """The reference-point reading's integral, derivative and last error, as vectors (um s, um/s, um)."""
        self.integral_vec = np.zeros(2)
        self.derivative_vec = np.zeros(2)
        self._last_e_vec: np.ndarray | None = None

    @property
    def has_path(self) -> bool:
        return len(self.points) >= 2

    @property
    def finished(self) -> bool:
        """True once the swarm has passed the end of the path's last segment."""
        return self.has_path and self.segment >= len(self.points) - 1

    def set_path(self, points_um: object, x: float | None = None, y: float | None = None) -> None:
        """Take up a (new) path: the same points keep the segment; new ones are entered at the nearest segment.

        Nearest means the earliest segment at most ``locate_tol_um`` farther than the nearest, moved on past
        the segments that eq. 7 (and ``switch_on_pass``) count as done, so noise at the start of a closed path
        does not put the swarm at its end.

        The integral is kept (the law continues without a jump); the derivative memory restarts on the new
        path's error so a changed geometry gives no derivative kick.
        """
        pts = distinct_points(points_um)
        if len(pts) == len(self.points) and np.array_equal(pts, self.points):
            return
        self.points = pts
        self._last_e = None
        if len(pts) < 2:
            self.segment = 0
            if self.reference is not None:
                self.reference.clear()
            return
        if x is None or y is None:
            self.segment = 0
            if self.reference is not None:
                self.reference.set_path(pts, float(pts[0, 0]), float(pts[0, 1]), 0)
            return
        sh = self.shaping
        # The earliest nearly-nearest segment, then on past the segments eq. 7 says are done (as step would).
        self.segment = geometry.advance(pts, locate_segment(pts, x, y, sh.locate_tol_um), x, y, sh.lambda_um,
                                        sh.switch_on_pass)
        if self.reference is not None:
            self._last_e_vec = None
            self.reference.set_path(pts, x, y, min(self.segment, len(pts) - 2))

    def clear(self) -> None:
        """Forget the path and the law's memory (no path, swarm lost)."""
        self.points = np.zeros((0, 2))
        self.reset()

    def reset(self) -> None:
        self.segment = 0
        self.integral = 0.0
        self.derivative = 0.0
        self._last_e = None
        self._last_stamp_ns = None
        self._vector_state()
        if self.reference is not None:
            self.reference.clear()

    def pause(self) -> None:
        """The swarm is out of sight: keep path, segment, integral and M_d, but integrate (and move M_d) over
        nothing of the gap."""
        self._last_e = None
        self._last_e_vec = None
        self._last_stamp_ns = None

    def idle(self, stamp_ns: int) -> Output:
        """A disabled command (field off) that carries the follower's state."""
        self._last_stamp_ns = stamp_ns
        return Output(0.0, 0.0, 0.0, 0.0, 0.0, 0, self.segment, False)

    def step(self, x: float, y: float, stamp_ns: int) -> Output:
        """The command for the swarm at (x, y) um seen at ``stamp_ns``."""
        sh = self.shaping
        if not self.has_path:
            return self.idle(stamp_ns)
        last = len(self.points) - 1
        self.segment = geometry.advance(self.points, self.segment, x, y, sh.lambda_um, sh.switch_on_pass)
        if self.segment >= last:
            return self.idle(stamp_ns)
        err = geometry.segment_error(self.points[self.segment], self.points[self.segment + 1], x, y)
        e = err.e_um
        dt = 0.0
        if self._last_stamp_ns is not None:
            dt = min(max((stamp_ns - self._last_stamp_ns) * 1e-9, 0.0), sh.max_dt_s)
        if self.reference is not None:
            self._last_stamp_ns = stamp_ns
            return self._step_reference(x, y, dt, err)
        case = laws.classify(e, sh.e_far_um, sh.e_on_um)
        if self._last_e is not None and dt > 0:
            if case != laws.CASE_FAR:  # conditional integration: no winding up while the angle is saturated
                lim = sh.integral_limit_um_s
                self.integral = max(-lim, min(lim, self.integral + self._last_e * dt))
            tau = self.derivative_tau_s
            self.derivative = (tau * self.derivative + (e - self._last_e)) / (tau + dt)
        elif self._last_e is None:
            self.derivative = 0.0
        self._last_e = e
        self._last_stamp_ns = stamp_ns
        u, s = self.law.control(e, self.integral, self.derivative)
        alpha_c = laws.compensation(case, e, u, sh.c_d, sh.alpha_c_max_rad)
        gamma = laws.pitch(case, u, sh.c_v, sh.gamma_m_rad, sh.gamma_min_rad, sh.pitch_law)
        return Output(laws.wrap_angle(err.alpha_l_rad + alpha_c), gamma, e, s, u, case, self.segment, True)

    def _step_reference(self, x: float, y: float, dt: float, err: geometry.SegmentError) -> Output:
        """The reference-point reading: the law on e = M - M_d, and eq. 8's M' = M_d' + c_m u as the command.

        The desired velocity v = M_d' + c_m u (u from the law on the vector e, its integral and derivative)
        gives the direction, limited to +-alpha_c_max_rad about the segment and never backward along it (a
        swarm ahead of M_d slows down instead of turning round), and the pitch |v| / speed_per_rad_um_s within
        [gamma_min, gamma_m]. Case I (|e| > e_far_um) runs at gamma_m and integrates nothing.
        """
        sh = self.shaping
        assert self.reference is not None
        ref = self.reference.step(x, y, dt, self.segment)
        e_vec = np.array([x - ref.x_um, y - ref.y_um])
        dist = float(np.hypot(*e_vec))
        case = laws.classify(dist, sh.e_far_um, sh.e_on_um)
        if self._last_e_vec is not None and dt > 0:
            if case != laws.CASE_FAR:
                self.integral_vec = self.integral_vec + self._last_e_vec * dt
                norm = float(np.hypot(*self.integral_vec))
                if norm > sh.integral_limit_um_s:
                    self.integral_vec = self.integral_vec * (sh.integral_limit_um_s / norm)
            tau = self.derivative_tau_s
            self.derivative_vec = (tau * self.derivative_vec + (e_vec - self._last_e_vec)) / (tau + dt)
        elif self._last_e_vec is None:
            self.derivative_vec = np.zeros(2)
        self._last_e_vec = e_vec
        u_vec, s_vec = self.law.control_vector(e_vec, self.integral_vec, self.derivative_vec)
        v = np.array([ref.vx_um_s, ref.vy_um_s]) + self.law.plant_gain * u_vec
        tx, ty = math.cos(err.alpha_l_rad), math.sin(err.alpha_l_rad)
        v_along = max(float(v[0] * tx + v[1] * ty), 0.0)
        v_cross = float(-v[0] * ty + v[1] * tx)
        alpha_c = math.atan2(v_cross, v_along) if (v_along > 0 or v_cross != 0) else 0.0
        alpha_c = max(-sh.alpha_c_max_rad, min(sh.alpha_c_max_rad, alpha_c))
        if case == laws.CASE_FAR:
            gamma = sh.gamma_m_rad
        else:
            gamma = max(sh.gamma_min_rad, min(math.hypot(v_along, v_cross) / sh.speed_per_rad_um_s, sh.gamma_m_rad))
        unit = e_vec / dist if dist > 0 else np.zeros(2)
        return Output(laws.wrap_angle(err.alpha_l_rad + alpha_c), gamma, dist, float(np.hypot(*s_vec)),
                      float(u_vec @ unit), case, self.segment, True, e_along_um=ref.lead_um, e_cross_um=err.e_um,
                      ref_x_um=ref.x_um, ref_y_um=ref.y_um)
