"""Frame-to-frame bookkeeping of detections: stable target ids and the swarm heading's pi ambiguity."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Track:
    """One target as the tracker knows it, in micrometres."""

    id: int
    x_um: float
    y_um: float
    radius_um: float
    active: bool
    stamp_ns: int
    vx_um_s: float = 0.0
    vy_um_s: float = 0.0
    missed: int = 0


class TargetTracker:
    """Keeps target ids stable by nearest-neighbour association within ``gate_um``.

    Each frame's circles are matched to the known tracks by minimum total distance (Hungarian assignment on
    the distances to each track's position predicted from its velocity); pairs farther than ``gate_um`` are
    not matched. An unmatched circle starts a new id; an unmatched track is kept at its prediction for
    ``coast_frames`` frames (a target the swarm covers for a moment keeps its id) and then dropped. A tracked
    (inactive) target stays inactive. Velocities are smoothed with factor ``velocity_alpha``.
    """

    def __init__(self, gate_um: float = 100.0, coast_frames: int = 5, velocity_alpha: float = 0.3) -> None:
        self.gate_um = gate_um
        self.coast_frames = coast_frames
        self.velocity_alpha = velocity_alpha
        self.tracks: list[Track] = []
        self.next_id = 0

    def update(self, circles: list[tuple[float, float, float, bool]], stamp_ns: int) -> list[Track]:
        """Associate this frame's circles ``(x_um, y_um, radius_um, active)``; returns the tracks to report."""
        pred = [self._predict(t, stamp_ns) for t in self.tracks]
        matched_tracks: set[int] = set()
        matched_circles: set[int] = set()
        if self.tracks and circles:
            cost = np.array([[math.hypot(c[0] - p[0], c[1] - p[1]) for c in circles] for p in pred])
            # scipy loads when a detector starts, not when the registry imports this module.
            from scipy.optimize import linear_sum_assignment

            rows, cols = linear_sum_assignment(cost)
            for ti, ci in zip(rows, cols, strict=True):
                if cost[ti, ci] <= self.gate_um:
                    self._correct(self.tracks[ti], circles[ci], stamp_ns)
                    matched_tracks.add(int(ti))
                    matched_circles.add(int(ci))
        kept = []
        for i, t in enumerate(self.tracks):
            if i not in matched_tracks:
                t.missed += 1
                if t.missed > self.coast_frames:
                    continue
            kept.append(t)
        for ci, c in enumerate(circles):
            if ci not in matched_circles:
                kept.append(Track(self.next_id, c[0], c[1], c[2], c[3], stamp_ns))
                self.next_id += 1
        self.tracks = sorted(kept, key=lambda t: t.id)
        return [self._reported(t, stamp_ns) for t in self.tracks]

    def predicted(self, stamp_ns: int) -> list[tuple[Track, float, float]]:
        """Every kept track with its position predicted at ``stamp_ns``."""
        return [(t, *self._predict(t, stamp_ns)) for t in self.tracks]

    def _predict(self, t: Track, stamp_ns: int) -> tuple[float, float]:
        dt = (stamp_ns - t.stamp_ns) * 1e-9
        return t.x_um + t.vx_um_s * dt, t.y_um + t.vy_um_s * dt

    def _correct(self, t: Track, c: tuple[float, float, float, bool], stamp_ns: int) -> None:
        dt = (stamp_ns - t.stamp_ns) * 1e-9
        if dt > 0 and t.active and c[3]:
            a = self.velocity_alpha
            t.vx_um_s = (1 - a) * t.vx_um_s + a * (c[0] - t.x_um) / dt
            t.vy_um_s = (1 - a) * t.vy_um_s + a * (c[1] - t.y_um) / dt
        if not c[3]:
            t.vx_um_s = t.vy_um_s = 0.0
        t.x_um, t.y_um, t.radius_um = c[0], c[1], c[2]
        t.active = t.active and c[3]
        t.stamp_ns, t.missed = stamp_ns, 0

    def _reported(self, t: Track, stamp_ns: int) -> Track:
        if t.missed == 0:
            return t
        x, y = self._predict(t, stamp_ns)
        return Track(t.id, x, y, t.radius_um, t.active, t.stamp_ns, t.vx_um_s, t.vy_um_s, t.missed)


def resolve_heading(axis_rad: float, previous: float | None, mode: str) -> float:
    """A ribbon's heading from its axis angle, which is only known modulo pi.

    ``mode = "axis"``: the representative in [-pi/2, pi/2). ``mode = "continuous"``: of the two directions
    along the axis the one closer to ``previous`` (the last reported heading), in (-pi, pi]; the first frame
    falls back to the axis representative.
    """
    axis = (axis_rad + math.pi / 2) % math.pi - math.pi / 2
    if mode == "axis" or previous is None:
        return axis
    flipped = axis + math.pi if axis < 0 else axis - math.pi
    diff = lambda a: abs((a - previous + math.pi) % (2 * math.pi) - math.pi)  # noqa: E731
    return axis if diff(axis) <= diff(flipped) else flipped
