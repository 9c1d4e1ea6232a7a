"""Frame-to-frame bookkeeping of detections: stable target ids with Kalman-filtered velocities, and the swarm
heading's pi ambiguity."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from swarmbus_plugins.prediction import Arena, CVState, cv_init, cv_predict, cv_reflect, cv_update, trajectory


@dataclass
class Track:
    """One target as the tracker knows it, in micrometres; ``state`` is its Kalman estimate (position and
    velocity with covariance) at ``stamp_ns``, the time of its last detection."""

    id: int
    x_um: float
    y_um: float
    radius_um: float
    active: bool
    stamp_ns: int
    vx_um_s: float = 0.0
    vy_um_s: float = 0.0
    missed: int = 0
    pos_std_um: float = 0.0
    vel_std_um_s: float = 0.0
    #: Seconds since the last detection (0 for a target seen in this frame).
    unseen_s: float = 0.0
    state: CVState | None = field(default=None, repr=False)


class TargetTracker:
    """Keeps target ids stable and estimates each target's velocity with a constant-velocity Kalman filter.

    Association: each frame's circles are matched to the known tracks by minimum total distance (Hungarian
    assignment on the distances to each track's predicted position); pairs farther than ``gate_um`` plus three
    standard deviations of the prediction are not matched. An unmatched circle starts a new id.

    Estimation (:mod:`swarmbus_plugins.prediction.kalman`): position measurements of std ``meas_std_um``,
    white-noise acceleration of density ``accel_q``, a new track's velocity unknown with std
    ``init_vel_std_um_s``. With an ``arena`` (the world's clearance field) the prediction between frames
    bounces off the walls as the targets do, and state and covariance are reflected with it, so the velocity
    stays right through a bounce; without one it is a straight line. A detection far off the prediction
    (beyond the 99.9 % ellipse) resets the velocity's uncertainty, so an unpredicted turn is followed at once.

    A target lost by the detector (covered by the swarm, or missed) keeps its id and is reported at its
    prediction, bounces included, with its position uncertainty growing with the time unseen (``unseen_s``
    says for how long); it is dropped once unseen for more than ``drop_s`` seconds and more than
    ``coast_frames`` frames. A tracked (inactive) target stays inactive, with zero velocity.
    """

    def __init__(self, gate_um: float = 100.0, coast_frames: int = 5, drop_s: float = 3.0,
                 meas_std_um: float = 3.0, accel_q: float = 1.0, init_vel_std_um_s: float = 20.0,
                 arena: Arena | None = None) -> None:
        self.gate_um = gate_um
        self.coast_frames = coast_frames
        self.drop_s = drop_s
        self.meas_std_um = meas_std_um
        self.accel_q = accel_q
        self.init_vel_std_um_s = init_vel_std_um_s
        self.arena = arena
        #: A detection this improbable under the prediction (squared Mahalanobis distance; 0.1 % for two
        #: degrees of freedom) resets the velocity's uncertainty, so the filter follows a manoeuvre at once.
        self.maneuver_chi2 = 13.8
        self.tracks: list[Track] = []
        self.next_id = 0

    def update(self, circles: list[tuple[float, float, float, bool]], stamp_ns: int) -> list[Track]:
        """Associate this frame's circles ``(x_um, y_um, radius_um, active)``; returns the tracks to report."""
        pred = [self._predict(t, stamp_ns) for t in self.tracks]
        matched_tracks: set[int] = set()
        matched_circles: set[int] = set()
        if self.tracks and circles:
            cost = np.array([[math.hypot(c[0] - p.x[0], c[1] - p.x[1]) for c in circles] for p in pred])
            # scipy loads when a detector starts, not when the registry imports this module.
            from scipy.optimize import linear_sum_assignment

            rows, cols = linear_sum_assignment(cost)
            for ti, ci in zip(rows, cols, strict=True):
                if cost[ti, ci] <= self.gate_um + 3.0 * pred[ti].pos_std_um:
                    self._correct(self.tracks[ti], pred[ti], circles[ci], stamp_ns)
                    matched_tracks.add(int(ti))
                    matched_circles.add(int(ci))
        kept = []
        for i, t in enumerate(self.tracks):
            if i not in matched_tracks:
                t.missed += 1
                if t.missed > self.coast_frames and (stamp_ns - t.stamp_ns) * 1e-9 > self.drop_s:
                    continue
            kept.append(t)
        for ci, c in enumerate(circles):
            if ci not in matched_circles:
                track = Track(self.next_id, c[0], c[1], c[2], c[3], stamp_ns)
                track.state = cv_init(c[0], c[1], self.meas_std_um, self.init_vel_std_um_s if c[3] else 0.0)
                self._publish_fields(track, track.state)
                kept.append(track)
                self.next_id += 1
        self.tracks = sorted(kept, key=lambda t: t.id)
        return [self._reported(t, stamp_ns) for t in self.tracks]

    def predicted(self, stamp_ns: int) -> list[tuple[Track, float, float]]:
        """Every kept track with its position predicted at ``stamp_ns``."""
        out = []
        for t in self.tracks:
            s = self._predict(t, stamp_ns)
            out.append((t, float(s.x[0]), float(s.x[1])))
        return out

    def _predict(self, t: Track, stamp_ns: int) -> CVState:
        """The track's estimate carried from its last detection to ``stamp_ns``, bounces included."""
        assert t.state is not None
        dt = (stamp_ns - t.stamp_ns) * 1e-9
        if dt <= 0 or not t.active:
            return t.state
        s = cv_predict(t.state, dt, self.accel_q)
        if self.arena is not None:
            x, y, vx, vy = t.state.x
            traj = trajectory(self.arena, x, y, vx, vy, t.radius_um, dt)
            if traj.bounces:
                (bx, by), = traj.at(dt)
                s = cv_reflect(s, (float(bx), float(by)), traj.reflection_at(dt))
        return s

    def _correct(self, t: Track, pred: CVState, c: tuple[float, float, float, bool], stamp_ns: int) -> None:
        if t.active and c[3]:
            innov = np.array([c[0] - pred.x[0], c[1] - pred.x[1]])
            cov = pred.P[:2, :2] + np.eye(2) * self.meas_std_um ** 2
            if float(innov @ np.linalg.solve(cov, innov)) > self.maneuver_chi2:
                # The target did not move as predicted (an unmodelled bounce, a push): forget the velocity.
                pred = CVState(pred.x.copy(), pred.P.copy())
                pred.P[2:, 2:] += np.eye(2) * self.init_vel_std_um_s ** 2
            s = cv_update(pred, (c[0], c[1]), self.meas_std_um)
        else:  # tracked: it has stopped where it is seen
            s = cv_init(c[0], c[1], self.meas_std_um, 0.0)
        t.state = s
        t.radius_um = c[2]
        t.active = t.active and c[3]
        t.stamp_ns, t.missed = stamp_ns, 0
        self._publish_fields(t, s)

    def _publish_fields(self, t: Track, s: CVState) -> None:
        t.x_um, t.y_um = float(s.x[0]), float(s.x[1])
        t.vx_um_s, t.vy_um_s = (float(s.x[2]), float(s.x[3])) if t.active else (0.0, 0.0)
        t.pos_std_um, t.vel_std_um_s = s.pos_std_um, s.vel_std_um_s if t.active else 0.0
        t.unseen_s = 0.0

    def _reported(self, t: Track, stamp_ns: int) -> Track:
        if t.missed == 0:
            return t
        s = self._predict(t, stamp_ns)
        out = Track(t.id, float(s.x[0]), float(s.x[1]), t.radius_um, t.active, t.stamp_ns, t.vx_um_s, t.vy_um_s,
                    t.missed, s.pos_std_um, t.vel_std_um_s, (stamp_ns - t.stamp_ns) * 1e-9, s)
        if t.active:
            out.vx_um_s, out.vy_um_s = float(s.x[2]), float(s.x[3])
            out.vel_std_um_s = s.vel_std_um_s
        return out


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
