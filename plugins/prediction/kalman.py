"""A constant-velocity Kalman filter for one target, as pure functions on (state, covariance).

State ``[x, y, vx, vy]`` in um and um/s; measurements are positions. The process noise is the white-noise
acceleration model with spectral density ``q`` ((um/s^2)^2 / Hz): the targets move at constant velocity, so
``q`` only has to cover the detector's sub-pixel jitter in the velocity estimate. A bounce is not noise: the
caller reflects state and covariance about the wall's normal (:func:`cv_reflect`), so the velocity keeps its
accuracy through it. Written out rather than taken from a filtering library because that reflection of the
covariance is the part that matters here, and the rest is six lines of linear algebra.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class CVState:
    """Mean ``x`` (4,) and covariance ``P`` (4, 4) of a target's position and velocity."""

    x: np.ndarray
    P: np.ndarray

    @property
    def pos_std_um(self) -> float:
        """The position's standard deviation, sqrt of the mean of its two variances."""
        return float(np.sqrt(0.5 * (self.P[0, 0] + self.P[1, 1])))

    @property
    def vel_std_um_s(self) -> float:
        """The velocity's standard deviation, sqrt of the mean of its two variances."""
        return float(np.sqrt(0.5 * (self.P[2, 2] + self.P[3, 3])))


def cv_init(x_um: float, y_um: float, meas_std_um: float, vel_std_um_s: float) -> CVState:
    """A new track at a measured position with unknown velocity (zero mean, std ``vel_std_um_s``)."""
    return CVState(np.array([x_um, y_um, 0.0, 0.0]),
                   np.diag([meas_std_um ** 2, meas_std_um ** 2, vel_std_um_s ** 2, vel_std_um_s ** 2]))


def transition(dt_s: float) -> np.ndarray:
    """The constant-velocity transition matrix over ``dt_s``."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt_s
    return f


def process_noise(dt_s: float, q: float) -> np.ndarray:
    """Discrete white-noise-acceleration covariance over ``dt_s`` with spectral density ``q``."""
    a = np.array([[dt_s ** 3 / 3.0, dt_s ** 2 / 2.0], [dt_s ** 2 / 2.0, dt_s]]) * q
    out = np.zeros((4, 4))
    out[np.ix_([0, 2], [0, 2])] = a
    out[np.ix_([1, 3], [1, 3])] = a
    return out


def cv_predict(s: CVState, dt_s: float, q: float) -> CVState:
    """The state ``dt_s`` later, without walls (see :func:`cv_reflect` for a bounce)."""
    f = transition(dt_s)
    return CVState(f @ s.x, f @ s.P @ f.T + process_noise(dt_s, q))


def cv_update(s: CVState, z_um: tuple[float, float], meas_std_um: float) -> CVState:
    """The state corrected by a measured position ``z_um`` of standard deviation ``meas_std_um``."""
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    innov = np.asarray(z_um, float) - h @ s.x
    cov = h @ s.P @ h.T + np.eye(2) * meas_std_um ** 2
    gain = s.P @ h.T @ np.linalg.inv(cov)
    p = (np.eye(4) - gain @ h) @ s.P
    return CVState(s.x + gain @ innov, 0.5 * (p + p.T))


def cv_reflect(s: CVState, xy_um: tuple[float, float], m: np.ndarray) -> CVState:
    """The state after bounces: position replaced by the bounced ``xy_um`` and velocity mapped by ``m`` (a
    product of reflections, 2x2), the covariance's position and velocity blocks mapped alike."""
    b = np.zeros((4, 4))
    b[:2, :2] = m
    b[2:, 2:] = m
    x = s.x.copy()
    x[:2] = xy_um
    x[2:] = m @ s.x[2:]
    return CVState(x, b @ s.P @ b.T)
