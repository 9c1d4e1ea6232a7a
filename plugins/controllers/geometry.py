"""Path geometry for path following: signed cross-track error and segment switching (eq. 7); locating a swarm
on a path is `swarmbus.contract.geometry.locate_segment`, shared with the reference point.

A path is an (N, 2) array of key points in micrometres; segment m runs from P_m to P_{m+1}. The signed
cross-track error is positive when the swarm is left of the segment (counter-clockwise of its direction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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
