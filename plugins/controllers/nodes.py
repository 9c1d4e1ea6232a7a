"""The controller nodes ``sm`` and ``pid``: thin wrappers that turn swarm and path messages into commands."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
from swarmbus_plugins.controllers.follower import Law, Output, PathFollower, Pid, Shaping, SlidingMode

from swarmbus.contract.geometry import distinct_points
from swarmbus.contract.messages import Command, SelectedPath, Swarm
from swarmbus.contract.plugin import Plugin, param

_READING = """
    Reading of the paper (Section II-C), where it is ambiguous:

    - The desired position M_d is the foot of the perpendicular from the swarm centre M onto the current
      segment P_m P_{m+1}, so e = M - M_d is the signed cross-track distance (um, positive left of the
      segment's direction). Progress along the segment is not an error: it is the pitch law's job.
    - The law's u is negative for a swarm left of the segment, and alpha_c = c_d * u turns it right (toward
      the segment); Case I uses alpha_c = -sgn(e) * pi/2, i.e. perpendicular *toward* the segment.
    - Case thresholds: Case I when |e| > e_far_um, Case III when |e| <= e_on_um, Case II between; in Case II
      alpha_c is limited to +-alpha_c_max_rad (<= pi/2) so the swarm never turns backward along the path.
    - Pitch (eqs. 20-21): the literal gamma_v = min(c_v * u, gamma_m) is negative for half the errors and zero
      on the path, which would stop the swarm. ``pitch_law = "slow_on_error"`` (default) reads it as
      gamma_v = min(gamma_m - c_v * |u|, gamma_m): full pitch on the path, slower where the error (and so |u|)
      grows; ``"paper"`` uses min(c_v * |u|, gamma_m). Both are floored at gamma_min_rad so the swarm keeps
      moving forward, and Case I uses gamma_m to return quickly.
    - Segment switching is eq. 7 (within lambda_um of P_{m+1}); with switch_on_pass the swarm also moves on
      once its projection has passed P_{m+1}, so a swarm that misses the small lambda disc does not turn back.
      At the end of the last segment the path is finished and the field is switched off (with stop_at_end
      the node then asks the host to end the run).
    - A new path is entered at its segment nearest to the swarm (ties, up to locate_tol_um: the earliest, so
      a swarm seen a little off the start of a closed path starts there, not at its end), the integral is kept
      and the derivative memory restarts, so replanning at 2 Hz or more gives no jump in the command.
    - Time is the swarm messages' stamps: the integral is a left Riemann sum over stamp differences, each
      interval capped at max_dt_s; nothing is integrated while the swarm is lost or in Case I (anti-windup,
      together with the clamp integral_limit_um_s).

    Every command carries e_um, s, u, case (1, 2, 3 of Fig. 3) and segment; enabled is False when there is no
    path, the path is empty (target_id -1), the swarm is lost, or the path is finished.

    The other reading, ``error_reading = "reference_point"`` (docs/twin.md section 7): eq. 8 contains M_d',
    so M_d is read as a point moving along the path at reference_speed_um_s, anchored where the swarm joins
    the first path, kept the same arc length ahead of the swarm when a new path arrives (no jump when
    replanning gives nearly the same path), never beyond the path's end, waiting while it leads the swarm by
    reference_max_lag_um (0: never). The law acts on the vector e = M - M_d (the boundary layer as
    s / max(|s|, boundary), the integral clamped in norm), and eq. 8 gives the desired velocity
    v = M_d' + c_m u (PID: c_m = 1); alpha_d is v's direction, limited to +-alpha_c_max_rad about the
    segment and never backward along it, and gamma_v = |v| / speed_per_rad_um_s within [gamma_min,
    gamma_m] (c_d, c_v and pitch_law are not used). Commands then carry e_um = |M - M_d|, s = |s|, u = the
    part of u along e, and e_along_um (the arc length by which the swarm lags M_d), e_cross_um (the signed
    cross-track distance) and ref_x_um, ref_y_um (M_d); in the cross-track reading these four are absent.
"""


@dataclass(frozen=True)
class SharedParams(Shaping):
    """The :class:`Shaping` every law shares, and what the node does once the path is finished."""

    stop_at_end: bool = param(False, "ask the host to end the run once the path is finished (path studies)")


@dataclass(frozen=True)
class SMParams(SharedParams):
    """Parameters of the sliding-mode controller."""

    c_m: float = param(1.0, "eq. 8: e' = c_m * u, the plant gain (um/s per unit u)", ge=1e-9)
    c_i: float = param(0.2, "eq. 9: weight of the integral in s = e + c_i * integral(e) (1/s)", ge=0.0)
    eps: float = param(5.0, "eq. 11: switching gain of the reaching law (um/s)", ge=0.0)
    k: float = param(1.0, "eq. 11: proportional gain of the reaching law (1/s)", ge=0.0)
    boundary_um: float = param(5.0, "boundary layer: sat(s / boundary_um) instead of sgn(s); 0 = the pure sign "
                               "function", ge=0.0)

    def follower_parts(self) -> tuple[Law, Shaping, float]:
        """The law, the shaping (these params) and the derivative filter (none) of a ``sm`` follower."""
        return SlidingMode(self.c_m, self.c_i, self.eps, self.k, self.boundary_um), self, 0.0


@dataclass(frozen=True)
class PIDParams(SharedParams):
    """Parameters of the PID controller."""

    kp: float = param(1.0, "proportional gain on e (u per um)", ge=0.0)
    ki: float = param(0.1, "integral gain on integral(e dt) (u per um s)", ge=0.0)
    kd: float = param(0.5, "derivative gain on e' (u per um/s)", ge=0.0)
    derivative_tau_s: float = param(0.2, "time constant of the first-order filter on e' (s); 0 = raw difference",
                                    ge=0.0)

    def follower_parts(self) -> tuple[Law, Shaping, float]:
        """The law, the shaping (these params) and the derivative filter of a ``pid`` follower."""
        return Pid(self.kp, self.ki, self.kd), self, self.derivative_tau_s


class _Controller(Plugin):
    kind: ClassVar[str] = "controller"
    inputs: ClassVar[tuple[str, ...]] = ("swarm", "path")
    outputs: ClassVar[tuple[str, ...]] = ("command",)
    default_rate_hz: ClassVar[float] = 0.0

    def start(self) -> None:
        self.follower = PathFollower(*self.params.follower_parts())
        self._path: SelectedPath | None = None
        self._points: np.ndarray | None = None
        self._stopped = False

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "path":
            self._path = msg
            self._points = distinct_points(msg.points_um)
        elif topic == "swarm":
            self._on_swarm(msg)

    def _on_swarm(self, swarm: Swarm) -> None:
        path = self._path
        parents: list[Any] = [swarm] + ([path] if path is not None else [])
        if path is None or path.target_id < 0 or self._points is None or len(self._points) < 2:
            self.follower.clear()
            out = self.follower.idle(swarm.stamp_ns)
        elif swarm.lost:
            self.follower.pause()
            out = self.follower.idle(swarm.stamp_ns)
        else:
            self.follower.set_path(self._points, swarm.x_um, swarm.y_um)
            out = self.follower.step(swarm.x_um, swarm.y_um, swarm.stamp_ns)
            if self.follower.finished and self.params.stop_at_end and not self._stopped:
                self._stopped = True
                self.node.request_stop("path finished")
        self.node.publish("command", command_of(swarm.stamp_ns, out), parents=parents)


def command_of(stamp_ns: int, out: Output) -> Command:
    """The command message of a follower output; the reference-point fields only where the reading set them,
    so a cross-track controller's commands are byte for byte what they were before the option existed."""
    fields = {k: v for k, v in asdict(out).items() if v is not None}
    return Command(stamp_ns=stamp_ns, **fields)


class SMController(_Controller):
    __doc__ = """The paper's sliding-mode (SM) motion controller (Section II-C, eqs. 7-21).

    Follows the selected path segment by segment. On the cross-track error e it computes the integral sliding
    surface s = e + c_i * integral(e dt) (eq. 9) and the control u = (-eps * sgn(s) - k * c_i * integral(e)
    - (k + c_i) * e) / c_m (eq. 13), which gives the reaching law s' = -eps * sgn(s) - k * s (eq. 11) on the
    plant e' = c_m * u (eq. 8); with boundary_um > 0, sat(s / boundary_um) replaces sgn against chattering.
    The direction alpha_d = alpha_l + alpha_c follows the three cases of Fig. 3 (eqs. 16-19) and the pitch
    gamma_v the velocity law (eqs. 20-21). With the lateral plant e' ~ v * sin(alpha_c), c_m is about the
    swarm speed times c_d, so only c_d / c_m matters for the direction.

    The discrete reaching law with step dt never increases V = s^2/2 when dt <= 2 / (k + eps / boundary_um)
    (boundary layer) or, with the pure sign function, dt < 2 / k outside the band |s| <= eps*dt / (2 - k*dt).
    """ + _READING

    name: ClassVar[str] = "sm"
    Params: ClassVar[type] = SMParams


class PIDController(_Controller):
    __doc__ = """The PID baseline motion controller, identical to ``sm`` except for the control law.

    u = -(kp * e + ki * integral(e dt) + kd * e') on the same cross-track error e, with the derivative
    filtered by a first-order lag (derivative_tau_s), the same anti-windup on the integral, the same cases,
    the same angle and pitch saturations and the same pitch law. ``s`` in its commands reports -u, the
    weighted error the law drives to zero.
    """ + _READING

    name: ClassVar[str] = "pid"
    Params: ClassVar[type] = PIDParams


def law_of(plugin: str, params: dict[str, Any]) -> tuple[Law, Shaping, float]:
    """The law, shaping and derivative filter a ``sm`` or ``pid`` node builds from a params table (checked)."""
    from swarmbus.contract.params import build_params

    cls = {c.name: c for c in (SMController, PIDController)}[plugin]
    return build_params(cls, params, where=f"{plugin}.params").follower_parts()
