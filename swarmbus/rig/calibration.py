"""Measurements that calibrate a rig before its first automatic run: the image scale, the coil's field per
ampere, and how the camera's axes sit relative to the coil's.

Pure functions over numpy arrays, each returning the estimate with its uncertainty; `swarmbus calibrate`
(swarmbus/cli/calibrate.py) feeds them and writes the profile fragment a rig profile extends. They measure
the rig, as the metrics measure a run; no part of the control scheme is here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from swarmbus.contract.errors import SwarmbusError


# --- image scale --------------------------------------------------------------------------------------------
@dataclass
class ScaleFit:
    """The image scale from a periodic target (a grid or a stage micrometer's rulings)."""

    um_per_px: float
    uncertainty_um_per_px: float
    period_px: float
    angle_rad: float
    #: The grid's second direction (None for parallel rulings): its period and the scale it gives.
    period2_px: float | None = None
    tiles: int = 0


def _power(gray: np.ndarray) -> np.ndarray:
    """The centred power spectrum of an image under a Hann window."""
    img = gray.astype(np.float64)
    img -= img.mean()
    img *= np.outer(np.hanning(img.shape[0]), np.hanning(img.shape[1]))
    return np.abs(np.fft.fftshift(np.fft.fft2(img))) ** 2


def _spectrum_peak(power: np.ndarray, exclude: Sequence[np.ndarray] = ()) -> tuple[np.ndarray, float]:
    """The strongest non-DC frequency (cycles per pixel, (fx, fy) with y down) of a spectrum, sub-bin."""
    rows, cols = power.shape
    cy, cx = rows // 2, cols // 2
    yy, xx = np.mgrid[0:rows, 0:cols]
    fy, fx = (yy - cy) / rows, (xx - cx) / cols
    # One half-plane (a real image's spectrum is symmetric), outside the window's DC lobe.
    mask = ((fx > 0) | ((fx == 0) & (fy > 0))) & (np.hypot(fx * cols, fy * rows) >= 3)
    for f in exclude:
        mask &= np.hypot(fx - f[0], fy - f[1]) * max(rows, cols) > 4
    p = np.where(mask, power, 0.0)
    r, c = np.unravel_index(int(np.argmax(p)), p.shape)

    def refine(a: float, b: float, m: float) -> float:  # parabolic fit of the log power through 3 bins
        la, lb, lm = (math.log(max(v, 1e-300)) for v in (a, b, m))
        den = la - 2 * lm + lb
        return 0.0 if den == 0 else 0.5 * (la - lb) / den

    dc = refine(power[r, c - 1], power[r, c + 1], power[r, c]) if 0 < c < cols - 1 else 0.0
    dr = refine(power[r - 1, c], power[r + 1, c], power[r, c]) if 0 < r < rows - 1 else 0.0
    return np.array([(c + dc - cx) / cols, (r + dr - cy) / rows]), float(p[r, c])


def _power_at(power: np.ndarray, f: np.ndarray) -> float:
    """The largest power within a bin of frequency ``f`` (0 inside the DC lobe)."""
    rows, cols = power.shape
    if np.hypot(f[0] * cols, f[1] * rows) < 3:
        return 0.0
    c, r = int(round(f[0] * cols)) + cols // 2, int(round(f[1] * rows)) + rows // 2
    return float(power[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2].max())


def _fundamental(power: np.ndarray) -> tuple[np.ndarray, float]:
    """The grid's fundamental: the strongest peak, or half of it while that half is strong too (thin lines put
    as much power into their harmonics as into the fundamental)."""
    f, peak = _spectrum_peak(power)
    while _power_at(power, f / 2) > 0.2 * peak:
        f = f / 2
        peak = _power_at(power, f)
    return f, peak


def grid_scale(gray: np.ndarray, pitch_um: float, tiles: int = 2) -> ScaleFit:
    """The image scale from a periodic target of ``pitch_um``: the spectrum's fundamental gives the period in
    pixels; the spread of the same estimate over ``tiles`` x ``tiles`` parts of the image gives its standard
    error. Works for line, dot and chessboard grids and for a stage micrometer, at any rotation."""
    if not (math.isfinite(pitch_um) and pitch_um > 0):
        raise SwarmbusError(f"--pitch-um {pitch_um!r}: the target's pitch must be a positive number of micrometres.")
    if gray.ndim != 2 or min(gray.shape) < 64:
        raise SwarmbusError("the calibration image must be a grayscale image of at least 64 x 64 pixels.")
    power = _power(gray)
    f, p1 = _fundamental(power)
    period = 1.0 / float(np.hypot(*f))
    if period * 4 > min(gray.shape):
        raise SwarmbusError(f"the image holds fewer than four periods of the target (period {period:.1f} px): "
                            f"zoom out or use a finer grid.")
    angle = math.atan2(-f[1], f[0])  # image rows run down; the angle is counted with y up
    f2, p2 = _spectrum_peak(power, exclude=[k * f for k in (1, 2, 3)])
    cross = abs(float(np.dot(f, f2)) / (np.hypot(*f) * np.hypot(*f2)))
    period2 = 1.0 / float(np.hypot(*f2)) if p2 > 0.2 * p1 and cross < 0.2 else None
    rows, cols = gray.shape
    estimates = []
    for i in range(tiles):
        for j in range(tiles):
            part = gray[i * rows // tiles:(i + 1) * rows // tiles, j * cols // tiles:(j + 1) * cols // tiles]
            if period * 4 <= min(part.shape):
                g, _ = _spectrum_peak(_power(part), exclude=[])
                if abs(np.hypot(*g) * period - 1) < 0.3:  # the same order of the same grid
                    estimates.append(1.0 / float(np.hypot(*g)))
    spread = float(np.std(estimates, ddof=1) / math.sqrt(len(estimates))) if len(estimates) > 1 else period * 0.01
    resolution = period**2 / max(rows, cols) / 10  # the sub-bin refinement's own limit
    sigma_period = math.hypot(spread, resolution)
    um_per_px = pitch_um / period
    return ScaleFit(um_per_px, um_per_px * sigma_period / period, period, angle, period2, len(estimates))


# --- coil field per ampere ------------------------------------------------------------------------------------
@dataclass
class AxisFit:
    """One coil axis: field = mT_per_A * current + offset_mT, from gaussmeter readings."""

    axis: str
    mT_per_A: float
    mT_per_A_std: float
    offset_mT: float
    #: Largest deviation from the line, as a percentage of the largest field measured.
    nonlinearity_pct: float
    readings: int


def coil_fit(currents_A: Sequence[float], fields_mT: Sequence[float], axis: str) -> AxisFit:
    """A straight-line fit of one axis' readings, with the slope's standard error and the nonlinearity."""
    i, b = np.asarray(currents_A, float), np.asarray(fields_mT, float)
    if len(i) < 3 or np.ptp(i) <= 0:
        raise SwarmbusError(f"axis {axis}: at least three readings at different currents are needed to fit the coil "
                            f"(got {len(i)}).")
    if not (np.isfinite(i).all() and np.isfinite(b).all()):
        raise SwarmbusError(f"axis {axis}: every current and field reading must be a finite number.")
    design = np.stack([i, np.ones_like(i)], axis=1)
    (slope, offset), *_ = np.linalg.lstsq(design, b, rcond=None)
    dof = len(i) - 2
    s2 = float(np.sum((b - design @ [slope, offset]) ** 2)) / dof if dof > 0 else 0.0
    cov = s2 * np.linalg.inv(design.T @ design)
    residual = b - (slope * i + offset)
    top = float(np.max(np.abs(b))) or 1.0
    return AxisFit(axis, float(slope), float(math.sqrt(max(cov[0, 0], 0.0))), float(offset),
                   float(100 * np.max(np.abs(residual)) / top), len(i))


# --- camera axes against coil axes ----------------------------------------------------------------------------
@dataclass
class AxesFit:
    """How the camera sees the coil's directions: a direction alpha in the coil's frame appears at
    ``rotation_rad + (-alpha if mirrored else alpha)`` in the image's frame."""

    rotation_rad: float
    mirrored: bool
    #: Root-mean-square angle between the observed motions and the fitted model.
    residual_rad: float
    directions: int


def axes_fit(commanded_rad: Sequence[float], observed_xy: Sequence[Sequence[float]]) -> AxesFit:
    """The rotation and mirror that map commanded field directions onto the observed motions (orthogonal
    Procrustes: the SVD of sum(v u^T) gives the best orthogonal map; its determinant says mirrored)."""
    a = np.asarray(commanded_rad, float)
    v = np.asarray(observed_xy, float).reshape(-1, 2)
    norms = np.hypot(v[:, 0], v[:, 1])
    keep = norms > 0
    if keep.sum() < 3 or len(set(np.round(np.mod(a[keep], 2 * math.pi), 3))) < 3:
        raise SwarmbusError("the swarm moved in fewer than three distinct field directions; the camera's axes "
                            "cannot be fitted. Check that the swarm is detected and the field moves it.")
    u = np.stack([np.cos(a[keep]), np.sin(a[keep])], axis=1)
    w = v[keep] / norms[keep, None]
    m = w.T @ u
    left, _, right = np.linalg.svd(m)
    rot = left @ right
    mirrored = bool(np.linalg.det(rot) < 0)
    if mirrored:
        rot = rot @ np.diag([1.0, -1.0])
    theta = math.atan2(rot[1, 0], rot[0, 0])
    predicted = theta + np.where(mirrored, -a[keep], a[keep])
    observed = np.arctan2(w[:, 1], w[:, 0])
    err = np.angle(np.exp(1j * (observed - predicted)))
    return AxesFit(theta, mirrored, float(np.sqrt(np.mean(err**2))), int(keep.sum()))
