"""Polyline geometry in the plane, as pure functions over numpy arrays: lengths and distances to a polyline.

A polyline is an (M, 2) array of vertices; segment i runs from vertex i to vertex i + 1, and a single vertex
stands for a point. Every figure is in the unit of the coordinates (micrometres throughout swarmbus). The
metrics (distance of the swarm to the selected path, trajectory and path lengths), the path follower
(nearest segment), the planners (eq. 5) and ``fixed_path`` all use these, so a length or a distance error
means the same everywhere.

numpy rather than shapely here: the follower needs the distance to every segment (shapely gives only the
minimum), and one vectorised formula serves the follower's single point and the metrics' thousands.
"""

from __future__ import annotations

import numpy as np


def as_polyline(points: object) -> np.ndarray:
    """The vertices as an (M, 2) float array (a flat [x0, y0, x1, y1, ...] sequence is accepted too)."""
    return np.asarray(points, dtype=float).reshape(-1, 2)


def distinct_points(points: object) -> np.ndarray:
    """The vertices as an (M, 2) float array with consecutive duplicates removed (a path's key points)."""
    pts = as_polyline(points)
    if len(pts) < 2:
        return pts
    keep = np.concatenate([[True], np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)])
    return pts[keep]


def polyline_length(points: object) -> float:
    """Summed segment lengths of a polyline (the paper's eq. 5 for a path); 0 for fewer than two vertices."""
    pts = as_polyline(points)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


def segment_distances(points: object, polyline: object) -> np.ndarray:
    """Distance of each point (N x 2) to each segment of a polyline (M x 2, M >= 2): an (N, M - 1) array.

    A zero-length segment counts as its vertex.
    """
    p = as_polyline(points)
    poly = as_polyline(polyline)
    a = poly[:-1]
    d = np.diff(poly, axis=0)
    len2 = np.einsum("ij,ij->i", d, d)
    len2 = np.where(len2 > 0, len2, 1.0)
    px, py = p[:, 0:1], p[:, 1:2]
    t = np.clip(((px - a[:, 0]) * d[:, 0] + (py - a[:, 1]) * d[:, 1]) / len2, 0.0, 1.0)
    return np.hypot(px - (a[:, 0] + t * d[:, 0]), py - (a[:, 1] + t * d[:, 1]))


def point_polyline_distance(points: object, polyline: object) -> np.ndarray:
    """Distance of each point (N x 2) to the nearest point of a polyline (M x 2; one vertex = a point)."""
    p = as_polyline(points)
    poly = as_polyline(polyline)
    if len(poly) == 1:
        return np.hypot(*(p - poly[0]).T)
    return segment_distances(p, poly).min(axis=1)


def locate_segment(polyline: np.ndarray, x: float, y: float, tol_um: float = 0.0) -> int:
    """Index of the segment nearest to (x, y); the first of the segments at most ``tol_um`` farther.

    Taking the earliest of nearly equal segments never skips progress: at the start of a closed path a
    swarm seen slightly off the start point (detection noise) starts at the beginning, not at the end.
    """
    if len(polyline) < 2:
        return 0
    dist = segment_distances(((x, y),), polyline)[0]
    return int(np.flatnonzero(dist <= dist.min() + max(tol_um, 0.0) + 1e-9)[0])
