"""A reference point M_d moving along a key-point path at a set speed: the paper's desired position (eq. 8).

Eq. 8 (e' = M' - M_d') contains the derivative of the desired position, so M_d can be read as a point that
moves along the path ahead of the swarm, and e = M - M_d then holds an along-track lag besides the cross-track
distance. This module is that point, as pure geometry over numpy arrays, shared by the controllers'
``error_reading = "reference_point"`` (which steers toward it) and by ``swarmbus report`` (which measures the
distance to it), so a report and a controller mean the same thing by "reference-point error".

The rules (docs/twin.md section 7):

- **Anchor**: on its first path M_d starts at the swarm's projection onto the path, where the swarm joins it.
- **Motion**: M_d moves along the path's arc length at ``speed_um_s`` and never beyond the path's end.
- **Waiting**: with ``max_lag_um`` > 0, M_d waits (stands still, never moves back) while it leads the swarm's
  projection by ``max_lag_um`` or more, so a stalled swarm is not left behind by an ever growing error; and it
  is pulled along ``max_lag_um`` behind a swarm that runs ahead of it (one slowed no further by a pitch floor).
- **A new path** keeps the lead: M_d is put the same arc length ahead of the swarm's projection onto the new
  path as it was on the old one (clamped to the new path), so replanning that gives nearly the same path
  moves M_d by about the difference of the two paths and the error does not jump; the same points change
  nothing. A negative lead (the swarm ahead of M_d) is kept too: on a path planned from the swarm, which
  starts at the swarm, M_d then lies behind the path's start on the line of its first segment, so a swarm
  ahead of its schedule is not forgiven at every replan (nor M_d made to jump forward to it).
- **The swarm's progress** is its projection onto one segment: the caller's (the controller passes the
  segment of eq. 7) or one tracked here, entered at the earliest segment at most ``locate_tol_um`` farther
  than the nearest (so a closed path is entered at its start) and moved on once the projection has passed
  the segment's end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarmbus.contract.geometry import distinct_points, locate_segment


@dataclass(frozen=True)
class ReferenceState:
    """Where M_d is after a step and how it moves."""

    #: Position of M_d (um).
    x_um: float
    y_um: float
    #: Arc length of M_d from the path's start (um).
    s_um: float
    #: Lead of M_d over the swarm's projection, in arc length (um): positive when the swarm lags behind M_d.
    lead_um: float
    #: Arc length of the swarm's projection onto the path (um).
    s_swarm_um: float
    #: M_d' (um/s): its rate along the path times the path's direction at M_d; zero while waiting or at the end.
    vx_um_s: float
    vy_um_s: float


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (um) at each key point, starting at 0."""
    if len(points) < 2:
        return np.zeros(len(points))
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])


def point_at(points: np.ndarray, cum: np.ndarray, s_um: float) -> tuple[float, float, float, float]:
    """The point at arc length ``s_um`` and the path's unit direction there.

    Beyond the end the point is the end; before the start (s < 0) it lies on the first segment's line, behind
    the start: where M_d is while it is behind a swarm that is ahead of it on a path planned from the swarm.
    """
    last = len(points) - 2
    j = min(max(int(np.searchsorted(cum, s_um, side="right")) - 1, 0), last)
    p0, p1 = points[j], points[j + 1]
    length = cum[j + 1] - cum[j]
    f = min((s_um - cum[j]) / length, 1.0) if length > 0 else 0.0
    if j > 0:
        f = max(f, 0.0)
    tx, ty = (p1 - p0) / length if length > 0 else (1.0, 0.0)
    return float(p0[0] + f * (p1[0] - p0[0])), float(p0[1] + f * (p1[1] - p0[1])), float(tx), float(ty)


def projection(points: np.ndarray, cum: np.ndarray, segment: int, x: float, y: float) -> float:
    """Arc length of the foot of (x, y) on segment ``segment``, clamped to that segment."""
    p0, p1 = points[segment], points[segment + 1]
    d = p1 - p0
    length = float(cum[segment + 1] - cum[segment])
    if length <= 0:
        return float(cum[segment])
    along = ((x - p0[0]) * d[0] + (y - p0[1]) * d[1]) / length
    return float(cum[segment] + min(max(along, 0.0), length))


def pass_segments(points: np.ndarray, segment: int, x: float, y: float) -> int:
    """``segment`` moved on while the projection of (x, y) has passed the segment's end (last: N - 2)."""
    last = len(points) - 2
    while segment < last:
        p0, p1 = points[segment], points[segment + 1]
        d = p1 - p0
        if (x - p0[0]) * d[0] + (y - p0[1]) * d[1] < float(d @ d):
            break
        segment += 1
    return segment


def advance(s_ref: float, s_swarm: float, dt_s: float, speed_um_s: float, length_um: float,
            max_lag_um: float) -> float:
    """M_d's arc length after ``dt_s``: ahead by speed * dt, waiting at a lead of ``max_lag_um`` (> 0) and
    pulled along at that distance behind a swarm that is ahead, never beyond the path's end and never back."""
    target = s_ref + max(speed_um_s, 0.0) * max(dt_s, 0.0)
    if max_lag_um > 0:
        target = min(max(target, s_swarm - max_lag_um), s_swarm + max_lag_um)
    return min(max(s_ref, target), length_um)


class ReferenceTrack:
    """M_d on the current path; call :meth:`set_path` for every path and :meth:`step` for every swarm sample."""

    def __init__(self, speed_um_s: float, max_lag_um: float = 0.0, locate_tol_um: float = 20.0) -> None:
        self.speed_um_s = float(speed_um_s)
        self.max_lag_um = float(max_lag_um)
        self.locate_tol_um = float(locate_tol_um)
        self.clear()

    def clear(self) -> None:
        """Forget the path: the next one anchors M_d at the swarm again."""
        self.points = np.zeros((0, 2))
        self.cum = np.zeros(0)
        self.segment = 0
        self.s_um = 0.0
        self.lead_um = 0.0

    @property
    def has_path(self) -> bool:
        return len(self.points) >= 2

    @property
    def length_um(self) -> float:
        return float(self.cum[-1]) if self.has_path else 0.0

    def set_path(self, points_um: object, x: float, y: float, segment: int | None = None) -> None:
        """Take up a path with the swarm at (x, y): anchor M_d on the first, keep the lead (either sign, at most
    to the path's end) on a new one."""
        pts = distinct_points(points_um)
        if len(pts) == len(self.points) and np.array_equal(pts, self.points):
            return
        lead = self.lead_um if self.has_path else 0.0
        if len(pts) < 2:
            self.clear()
            return
        self.points, self.cum = pts, arc_lengths(pts)
        self.segment = self._segment(x, y, segment, entering=True)
        s_swarm = projection(self.points, self.cum, self.segment, x, y)
        if self.max_lag_um > 0:
            lead = max(lead, -self.max_lag_um)
        self.s_um = min(s_swarm + lead, self.length_um)
        self.lead_um = self.s_um - s_swarm

    def _segment(self, x: float, y: float, segment: int | None, entering: bool) -> int:
        last = len(self.points) - 2
        if segment is not None:
            return min(max(int(segment), 0), last)
        seg = locate_segment(self.points, x, y, self.locate_tol_um) if entering else self.segment
        return pass_segments(self.points, seg, x, y)

    def step(self, x: float, y: float, dt_s: float, segment: int | None = None) -> ReferenceState:
        """Move M_d on by ``dt_s`` seconds with the swarm at (x, y) (on ``segment`` where the caller knows it)."""
        if not self.has_path:
            raise ValueError("ReferenceTrack.step before a path of at least two points was set")
        self.segment = self._segment(x, y, segment, entering=False)
        s_swarm = projection(self.points, self.cum, self.segment, x, y)
        s_new = advance(self.s_um, s_swarm, dt_s, self.speed_um_s, self.length_um, self.max_lag_um)
        if dt_s > 0:
            rate = (s_new - self.s_um) / dt_s
        else:  # no interval yet: the rate M_d would move at from here
            moving = s_new < self.length_um and (self.max_lag_um <= 0 or s_new - s_swarm < self.max_lag_um)
            rate = self.speed_um_s if moving else 0.0
        self.s_um = s_new
        self.lead_um = s_new - s_swarm
        px, py, tx, ty = point_at(self.points, self.cum, s_new)
        return ReferenceState(px, py, s_new, self.lead_um, s_swarm, rate * tx, rate * ty)


def reference_points(t_s: np.ndarray, xy_um: np.ndarray, path_index: np.ndarray, paths: list[np.ndarray | None],
                     speed_um_s: float, max_lag_um: float, max_dt_s: float = 0.5,
                     locate_tol_um: float = 20.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M_d (N, 2), its lead over the swarm (N,) and the swarm's arc length (N,) at every sample of a swarm run
    along the selected paths.

    ``path_index[i]`` names the path of ``paths`` selected at sample i (-1 or a None path: none, NaN out; M_d
    is anchored again on the next path). Intervals between samples are capped at ``max_dt_s`` as a controller
    caps them, so a gap in the samples does not run M_d away.
    """
    track = ReferenceTrack(speed_um_s, max_lag_um, locate_tol_um)
    out = np.full((len(t_s), 2), np.nan)
    lead = np.full(len(t_s), np.nan)
    s_swarm = np.full(len(t_s), np.nan)
    last_t: float | None = None
    for i, (t, (x, y), k) in enumerate(zip(t_s, xy_um, path_index, strict=True)):
        path = paths[k] if k >= 0 else None
        if path is None or len(path) < 2:
            track.clear()
            last_t = None
            continue
        track.set_path(path, float(x), float(y))
        dt = 0.0 if last_t is None else min(max(float(t) - last_t, 0.0), max_dt_s)
        last_t = float(t)
        st = track.step(float(x), float(y), dt)
        out[i] = (st.x_um, st.y_um)
        lead[i] = st.lead_um
        s_swarm[i] = st.s_swarm_um
    return out, lead, s_swarm


def progress_speed(t_s: np.ndarray, s_swarm_um: np.ndarray, path_index: np.ndarray,
                   paths: list[np.ndarray | None]) -> float:
    """The swarm's mean speed of progress along the selected paths (um/s): the arc length its projection gained
    over the intervals within one path (the same points count as one path), over those intervals' time."""
    same = np.zeros(max(len(t_s) - 1, 0), dtype=bool)
    for i in range(len(same)):
        a, b = path_index[i], path_index[i + 1]
        pa, pb = (paths[a] if a >= 0 else None), (paths[b] if b >= 0 else None)
        same[i] = pa is not None and pb is not None and (a == b or (len(pa) == len(pb) and np.array_equal(pa, pb)))
    ds, dt = np.diff(s_swarm_um), np.diff(t_s)
    ok = same & ~np.isnan(ds)
    return float(ds[ok].sum() / dt[ok].sum()) if ok.any() and dt[ok].sum() > 0 else 0.0
