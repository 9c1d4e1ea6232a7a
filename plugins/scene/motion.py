"""The figures a person plots while watching a run: the swarm's distance to its path and its speed.

Published by the scene tool on ``motion`` (``swarmbus.Motion``) so a Foxglove plot reads them live and from
the recording; the definitions follow the report's (swarmbus.analysis.metrics): the distance from the swarm
to the polyline of the selected path, and |displacement| over a sliding window.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from swarmbus.contract.messages import Header


class Motion(Header, kw_only=True):
    """The detected swarm's distance to the selected path (um, -1 without a path) and its speed (um/s)."""

    distance_error_um: float = -1.0
    speed_um_s: float = 0.0
    heading_rad: float = 0.0


def distance_to_polyline(points_um: np.ndarray, x_um: float, y_um: float) -> float:
    """Shortest distance (um) from (x, y) to a polyline of (n, 2) points; a single point counts as one."""
    pts = np.asarray(points_um, float).reshape(-1, 2)
    if len(pts) == 0:
        return math.nan
    p = np.array([x_um, y_um])
    if len(pts) == 1:
        return float(np.hypot(*(p - pts[0])))
    a, b = pts[:-1], pts[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(axis=1), 1e-12)
    t = np.clip(((p - a) * ab).sum(axis=1) / denom, 0.0, 1.0)
    nearest = a + t[:, None] * ab
    return float(np.min(np.hypot(*(p - nearest).T)))


class SpeedWindow:
    """Speed over the last ``window_s`` of position samples: |xy(t) - xy(t - window)| / elapsed."""

    def __init__(self, window_s: float) -> None:
        self.window_ns = int(window_s * 1e9)
        self.samples: deque[tuple[int, float, float]] = deque()

    def add(self, stamp_ns: int, x_um: float, y_um: float) -> float:
        """Add a sample and return the speed (um/s) over the window ending at it (0 until time has passed)."""
        if self.samples and stamp_ns <= self.samples[-1][0]:
            return self.speed()
        self.samples.append((stamp_ns, x_um, y_um))
        while len(self.samples) > 2 and self.samples[-1][0] - self.samples[1][0] >= self.window_ns:
            self.samples.popleft()
        return self.speed()

    def speed(self) -> float:
        if len(self.samples) < 2:
            return 0.0
        (t0, x0, y0), (t1, x1, y1) = self.samples[0], self.samples[-1]
        return math.hypot(x1 - x0, y1 - y0) / ((t1 - t0) * 1e-9)
