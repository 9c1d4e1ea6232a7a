"""The control laws as pure functions: the sliding-mode module (eqs. 8-15), the PID baseline, the direction
control of Fig. 3 (eqs. 16-19) and the velocity control (eqs. 20-21).

Sign convention: ``e`` is the signed cross-track error, positive when the swarm is left of the segment; a
negative ``u`` turns the swarm clockwise (right), so a swarm left of the segment is steered back toward it.
"""

from __future__ import annotations

import math

import numpy as np

#: Case numbers of Fig. 3, as carried in ``Command.case``.
CASE_FAR, CASE_DEVIATED, CASE_ON = 1, 2, 3


def sgn(x: float) -> float:
    """The sign function of eq. 12 (0 at 0)."""
    return 1.0 if x > 0 else -1.0 if x < 0 else 0.0


def switching(s: float, phi: float) -> float:
    """sgn(s) for ``phi`` = 0, else the boundary-layer saturation sat(s / phi) against chattering."""
    if phi <= 0:
        return sgn(s)
    return max(-1.0, min(1.0, s / phi))


def switching_vector(s: np.ndarray, phi: float) -> np.ndarray:
    """The vector sgn (s / |s|, 0 at 0) for ``phi`` = 0, else the boundary layer s / max(|s|, phi).

    The rotation-invariant form of :func:`switching` for a vector error: the same law in any frame.
    """
    n = float(np.hypot(*s))
    if phi <= 0:
        return s / n if n > 0 else np.zeros(2)
    return s / max(n, phi)


def sm_control_vector(e: np.ndarray, integral: np.ndarray, c_m: float, c_i: float, eps: float, k: float,
                      phi: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 13 on a vector error e = M - M_d (reference-point reading): the vector u and the surface s."""
    s = e + c_i * integral
    u = (-eps * switching_vector(s, phi) - k * c_i * integral - (k + c_i) * e) / c_m
    return u, s


def sliding_surface(e: float, integral: float, c_i: float) -> float:
    """The integral sliding surface s = e + c_i * integral(e dt) (eq. 9)."""
    return e + c_i * integral


def sm_control(e: float, integral: float, c_m: float, c_i: float, eps: float, k: float,
               phi: float = 0.0) -> tuple[float, float]:
    """The sliding-mode control signal u of eq. 13 and the surface s it was computed from.

    With the plant e' = c_m * u (eq. 8) this u makes s' = -eps * sgn(s) - k * s (eq. 11); ``phi`` > 0 replaces
    sgn by sat(s / phi).
    """
    s = sliding_surface(e, integral, c_i)
    u = (-eps * switching(s, phi) - k * c_i * integral - (k + c_i) * e) / c_m
    return u, s


def reaching_step(s: float, dt: float, eps: float, k: float, phi: float = 0.0) -> float:
    """One forward-Euler step of the reaching law (eq. 11): s + dt * (-eps * sgn(s) - k * s).

    This is exactly how s evolves when :func:`sm_control` drives the discrete plant e += dt * c_m * u with
    the integral updated by dt * e. V = s^2 / 2 never increases if dt <= :func:`max_step_s` and, for the pure
    sign function (phi = 0), outside the quasi-sliding band :func:`chatter_band`.
    """
    return s + dt * (-eps * switching(s, phi) - k * s)


def max_step_s(eps: float, k: float, phi: float = 0.0) -> float:
    """The largest step for which the discrete reaching law never increases V = s^2 / 2.

    With a boundary layer the step must keep the contraction 1 - dt * (k + eps / phi) >= -1, so
    dt <= 2 / (k + eps / phi); with the pure sign function dt < 2 / k (and V only decreases outside the band).
    """
    rate = k + (eps / phi if phi > 0 else 0.0)
    return math.inf if rate <= 0 else 2.0 / rate


def chatter_band(dt: float, eps: float, k: float) -> float:
    """Half-width of the band |s| <= eps*dt / (2 - k*dt) inside which the pure sign law may chatter."""
    return eps * dt / max(2.0 - k * dt, 1e-12)


def pid_control(e: float, integral: float, derivative: float, kp: float, ki: float, kd: float) -> float:
    """The PID baseline on the same error: u = -(kp * e + ki * integral(e) + kd * e').

    Linear, so it applies unchanged to vector errors (numpy arrays) in the reference-point reading.
    """
    return -(kp * e + ki * integral + kd * derivative)


def classify(e: float, e_far_um: float, e_on_um: float) -> int:
    """The case of Fig. 3: 1 far from the segment (|e| > e_far), 3 on it (|e| <= e_on), else 2 (deviated)."""
    if abs(e) > e_far_um:
        return CASE_FAR
    if abs(e) <= e_on_um:
        return CASE_ON
    return CASE_DEVIATED


def compensation(case: int, e: float, u: float, c_d: float, alpha_c_max: float) -> float:
    """The compensation angle alpha_c: pi/2 toward the segment (eq. 16), c_d * u (eq. 17) or 0 (eq. 19).

    In Case II the angle is limited to +-alpha_c_max (at most pi/2), so the swarm never turns backward.
    """
    if case == CASE_FAR:
        return -sgn(e) * math.pi / 2
    if case == CASE_ON:
        return 0.0
    return max(-alpha_c_max, min(alpha_c_max, c_d * u))


def pitch(case: int, u: float, c_v: float, gamma_m: float, gamma_min: float, law: str) -> float:
    """The pitch angle gamma_v = s(c_v * u, gamma_m) (eqs. 20-21) in the reading named by ``law``.

    ``slow_on_error``: gamma_v = min(gamma_m - c_v * |u|, gamma_m), full pitch on the path and slower as the
    control effort (the error) grows; ``paper``: gamma_v = min(c_v * |u|, gamma_m). Both are floored at
    ``gamma_min`` so the swarm keeps moving forward; Case I (far away) always uses gamma_m to return quickly.
    """
    if case == CASE_FAR:
        return gamma_m
    if law == "paper":
        raw = c_v * abs(u)
    elif law == "slow_on_error":
        raw = gamma_m - c_v * abs(u)
    else:
        raise ValueError(f"unknown pitch law {law!r}")
    return max(gamma_min, min(raw, gamma_m))


def wrap_angle(a: float) -> float:
    """The angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0:
        a += 2 * math.pi
    return a - math.pi
