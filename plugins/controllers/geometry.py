"""Path geometry for path following: signed cross-track error, segment switching (eq. 7), locating a swarm.

A path is an (N, 2) array of key points in micrometres; segment m runs from P_m to P_{m+1}. The signed
cross-track error is positive when the swarm is left of the segment (counter-clockwise of its direction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from swarmbus.contract.geometry import segment_distances


@dataclass(frozen=True)
class SegmentError:
    """Where a point lies relative to one segment."""

    #: Signed distance to the segment's line, um; positive left of the direction P_m -> P_{m+1}.
    e_um: float
    #: Distance along the segment from P_m to the foot of the perpendicular, um (may be < 0 or > length).
    along_um: float
    length_um: float
    #: Angle of the segment to the X axis, rad (alpha_l of Fig. 3).
    alpha_l_rad: float


def as_points(points_um: object) -> np.ndarray:
    """Key points as an (N, 2) float array with consecutive duplicates removed."""
    pts = np.asarray(points_um, dtype=float).reshape(-1, 2)
    if len(pts) < 2:
        return pts
    keep = np.concatenate([[True], np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)])
    return pts[keep]


def segment_error(p0: np.ndarray, p1: np.ndarray, x: float, y: float) -> SegmentError:
    """The signed cross-track error and along-track position of (x, y) relative to segment p0 -> p1."""
    dx, dy = float(p1[0] - p0[0]), float(p1[1] - p0[1])
    length = math.hypot(dx, dy)
    rx, ry = x - float(p0[0]), y - float(p0[1])
    if length < 1e-12:
        return SegmentError(0.0, 0.0, 0.0, 0.0)
    tx, ty = dx / length, dy / length
    return SegmentError(e_um=tx * ry - ty * rx, along_um=tx * rx + ty * ry, length_um=length,
                        alpha_l_rad=math.atan2(dy, dx))


def locate(points: np.ndarray, x: float, y: float, tol_um: float = 0.0) -> int:
    """Index of the segment nearest to (x, y); the first of the segments at most ``tol_um`` farther.

    Taking the earliest of nearly equal segments never skips progress: at the start of a closed path a
    swarm seen slightly off the start point (detection noise) starts at the beginning, not at the end.
    """
    if len(points) < 2:
        return 0
    dist = segment_distances(((x, y),), points)[0]
    return int(np.flatnonzero(dist <= dist.min() + max(tol_um, 0.0) + 1e-9)[0])


def advance(points: np.ndarray, segment: int, x: float, y: float, lambda_um: float,
            switch_on_pass: bool) -> int:
    """The segment to follow after eq. 7: move on while the swarm is within ``lambda_um`` of P_{m+1}.

    With ``switch_on_pass`` the swarm also moves on once its projection has passed P_{m+1}, so a swarm that
    misses the lambda disc (noise, a corner) does not turn back to it. Returns N-1 when the path is finished.
    """
    last = len(points) - 1
    while segment < last:
        p0, p1 = points[segment], points[segment + 1]
        if math.hypot(x - p1[0], y - p1[1]) < lambda_um:
            segment += 1
            continue
        if switch_on_pass:
            err = segment_error(p0, p1, x, y)
            if err.along_um >= err.length_um:
                segment += 1
                continue
        break
    return segment
