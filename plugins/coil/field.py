"""The rotating magnetic field of a three-axis Helmholtz coil, and the coil currents that make it.

A rotating field of magnitude B and frequency f turns in a plane spanned by two orthonormal vectors u, v:
B(t) = B (cos(2 pi f t) u + s sin(2 pi f t) v), s = +1 or -1 the sense of rotation, so the rotation axis is
s (u x v) and |B(t)| = B at every phase. The command's direction angle alpha_d (from +x towards +y in the
arena plane) and pitch angle gamma_v place that plane; with d = (cos alpha, sin alpha, 0) and z up:

- ``"pitched"`` (default; a ribbon-like swarm of the paper): u = (cos g cos a, cos g sin a, sin g),
  v = (-sin a, cos a, 0). With gamma_v = 0 the field turns in the arena plane (axis z) and the swarm spins
  in place; the pitch tilts the rotation plane up by gamma_v towards alpha_d (the axis leans from z by
  gamma_v away from alpha_d), and the swarm moves along alpha_d the faster, the larger the pitch.
- ``"rolling"`` (a rolling or tumbling swarm): axis cos g (z x d) + sin g z, u = d; with gamma_v = 0 the field
  turns in the vertical plane containing d, rolling the swarm along alpha_d; the pitch tilts the axis out of
  the arena plane.
- ``"helical"`` (helical swimmers): axis (cos g cos a, cos g sin a, sin g), u = (-sin a, cos a, 0); the swimmer
  screws along its axis, pointing at alpha_d and elevated by gamma_v.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

CONVENTIONS = ("pitched", "rolling", "helical")


def rotation_frame(alpha_d: float, gamma_v: float, convention: str = "pitched") -> tuple[np.ndarray, np.ndarray]:
    """The orthonormal vectors (u, v) spanning the rotation plane; the axis is u x v."""
    ca, sa, cg, sg = math.cos(alpha_d), math.sin(alpha_d), math.cos(gamma_v), math.sin(gamma_v)
    if convention == "pitched":
        u = np.array([cg * ca, cg * sa, sg])
        v = np.array([-sa, ca, 0.0])
    elif convention == "rolling":
        axis = np.array([-sa * cg, ca * cg, sg])
        u = np.array([ca, sa, 0.0])
        v = np.cross(axis, u)
    elif convention == "helical":
        axis = np.array([cg * ca, cg * sa, sg])
        u = np.array([-sa, ca, 0.0])
        v = np.cross(axis, u)
    else:
        raise ValueError(f"convention must be one of {CONVENTIONS}, not {convention!r}")
    return u, v


def rotation_axis(alpha_d: float, gamma_v: float, convention: str = "pitched", sense: int = 1) -> np.ndarray:
    """The unit vector the field turns about (right-handed for ``sense`` = +1)."""
    u, v = rotation_frame(alpha_d, gamma_v, convention)
    return sense * np.cross(u, v)


def field_vector(t: float | np.ndarray, alpha_d: float, gamma_v: float, B: float = 10.0, f: float = 10.0,
                 convention: str = "pitched", sense: int = 1) -> np.ndarray:
    """The field (bx, by, bz) in mT at time ``t`` (seconds; an array gives one row per time)."""
    u, v = rotation_frame(alpha_d, gamma_v, convention)
    phase = 2.0 * math.pi * f * np.asarray(t, float)
    return B * (np.cos(phase)[..., None] * u + sense * np.sin(phase)[..., None] * v)


def currents_for_field(field_mT: np.ndarray, mT_per_A: Sequence[float]) -> np.ndarray:
    """Per-axis coil currents (A) that make ``field_mT``, each axis producing ``mT_per_A`` per ampere."""
    return np.asarray(field_mT, float) / np.asarray(mT_per_A, float)


def limit_currents(target_A: np.ndarray, previous_A: np.ndarray, dt_s: float, max_A: Sequence[float],
                   max_slew_A_s: Sequence[float]) -> tuple[np.ndarray, list[str]]:
    """``target_A`` within the per-axis current and slew-rate limits, and which limits acted.

    Both limits scale the whole vector (the current vector, then the step from ``previous_A``) by one factor,
    so the field keeps its direction and only its magnitude or its rate of change is reduced. ``previous_A``
    is assumed within the current limit; the result then stays within it (a step towards a point inside a
    box ends inside the box). A non-finite target, previous value or limit gives zero currents.
    """
    target = np.asarray(target_A, float)
    prev = np.asarray(previous_A, float)
    max_a = np.asarray(max_A, float)
    if not (np.all(np.isfinite(target)) and np.all(np.isfinite(prev)) and np.all(np.isfinite(max_a))
            and np.all(max_a > 0) and np.all(np.isfinite(np.asarray(max_slew_A_s, float)))):
        # NaN compares false against every bound, so it would pass both limits below: switch off instead.
        return np.zeros(3), ["non-finite: off"]
    limited = []
    peak = np.max(np.abs(target) / max_a)
    if peak > 1.0:
        target = target / peak
        limited.append("current limit")
    step = target - prev
    max_step = np.asarray(max_slew_A_s, float) * max(dt_s, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.abs(step) > 0, np.abs(step) / np.maximum(max_step, 1e-300), 0.0)
    worst = float(np.max(ratio))
    if worst > 1.0:
        target = prev + step / worst
        limited.append("slew limit")
    return target, limited
