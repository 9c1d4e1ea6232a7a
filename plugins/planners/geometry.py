"""Exact collision geometry of a world for planners: walls, the arena border and the collision buffer sigma_h.

A point or segment is valid when its Euclidean distance to every wall and to the arena border is at least
sigma_h (the collision buffer layer of the paper's eq. 1). Distances are computed exactly by GEOS (shapely)
against the wall polygons, so a segment can never cut a wall's corner the way a sampled check can. A raster
of the distance to the walls (:class:`ClearanceMap`) first settles the points and segments that are clearly
free or clearly blocked with proven bounds; GEOS decides the rest, so the answer stays exact.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import cv2
import numpy as np
import shapely
import shapely.ops
from shapely.geometry.polygon import orient

from swarmbus.contract.geometry import polyline_length as path_length  # noqa: F401 (the planners' eq. 5)

#: Numerical slack in micrometres: a clearance of sigma_h - TOL_UM still counts as respecting the buffer.
TOL_UM = 1e-6


def buffer_threshold(sigma_um: float) -> float:
    """The distance below which a geometry violates a buffer of ``sigma_um`` (touching a wall always does)."""
    return max(sigma_um - TOL_UM, 0.0)


def blocked_by_points(p: np.ndarray, q: np.ndarray, points: np.ndarray, sigma_um: float) -> np.ndarray:
    """A vectorised proof of collision: True for each segment p[i]-q[i] that passes within the buffer of one
    of ``points`` (points of the walls, such as their corners: shape (M, 2) for all segments, or (N, M, 2)
    per segment); False proves nothing."""
    thr = buffer_threshold(sigma_um)
    if points.size == 0 or len(p) == 0:
        return np.zeros(len(p), bool)
    px, py = p[:, 0:1], p[:, 1:2]
    dx, dy = q[:, 0:1] - px, q[:, 1:2] - py
    vx, vy = points[..., 0] - px, points[..., 1] - py
    t = np.clip((vx * dx + vy * dy) / np.maximum(dx * dx + dy * dy, 1e-300), 0.0, 1.0)
    vx -= t * dx
    vy -= t * dy
    return (vx * vx + vy * vy < thr * thr).any(axis=1)


#: Points along a segment at which :class:`ClearanceMap` looks for a proof that it is blocked.
PROBES = 8
#: Batches of at least this many segments are screened by the raster before the exact check.
RASTER_MIN = 4


class ClearanceMap:
    """Proven bounds on the distance of any point to the walls, from a raster of the walls and OpenCV's exact
    Euclidean distance transform, so that most validity queries need no GEOS call.

    The walls are drawn (filled, and their outlines) into a grid of ``cell_um`` pixels over the arena; the
    distance transform gives each pixel centre its distance ``D`` to the nearest wall pixel centre. Every
    wall point lies within 1.5 cells of a drawn pixel centre and every drawn centre within 1.5 cells of a
    wall (measured: at most 1.3 and 1.5 cells over the builtin mazes and generated worlds), and a point lies
    within 0.71 cells of its pixel's centre, so the true distance to the walls lies in ``D -+ SLACK_CELLS``
    cells. Wall parts outside the arena are left out: they are farther than the border, whose distance is
    computed exactly. Points are settled by these bounds (GEOS decides those near the buffer's edge). A
    segment is proven blocked when one of a few points along it lies within the buffer by the upper bound;
    proving a segment free would take dense samples, and in mazes, whose corridors are barely wider than the
    buffered swarm, little can be proven free, so GEOS checks every segment not proven blocked.
    """

    #: Half-width of the interval around the raster distance, in cells (0.71 + 1.5, rounded up).
    SLACK_CELLS = 2.5

    #: Target cell size in micrometres, and the bounds on the cells along the longer side.
    CELL_UM, MIN_CELLS, MAX_CELLS = 8.0, 128, 512

    def __init__(self, walls: shapely.Geometry, width_um: float, height_um: float, cells: int | None = None) -> None:
        self.width_um, self.height_um = width_um, height_um
        longest = max(width_um, height_um, 1e-9)
        if cells is None:
            cells = min(max(math.ceil(longest / self.CELL_UM), self.MIN_CELLS), self.MAX_CELLS)
        self.cell_um = longest / cells
        self.shape = (max(1, math.ceil(height_um / self.cell_um)), max(1, math.ceil(width_um / self.cell_um)))
        mask = np.full(self.shape, 255, np.uint8)
        rings = []
        for poly in getattr(walls, "geoms", [walls]):
            if poly.is_empty or poly.geom_type != "Polygon":
                continue
            for ring in (poly.exterior, *poly.interiors):
                # pixel centres at integer coordinates; 8 bits of sub-pixel precision
                rings.append(np.round((np.asarray(ring.coords) / self.cell_um - 0.5) * 256).astype(np.int32))
        self.empty = not rings
        if rings:
            exteriors = [np.round((np.asarray(p.exterior.coords) / self.cell_um - 0.5) * 256).astype(np.int32)
                         for p in getattr(walls, "geoms", [walls]) if p.geom_type == "Polygon" and not p.is_empty]
            cv2.fillPoly(mask, exteriors, 0, lineType=cv2.LINE_8, shift=8)
            cv2.polylines(mask, rings, True, 0, thickness=1, lineType=cv2.LINE_8, shift=8)
        self.distance_um = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        self.distance_um *= np.float32(self.cell_um)

    def bounds(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds on the clearance (walls and border) of points inside the arena."""
        border = self._border(pts)
        if self.empty:
            return border, border
        row, col = self._cells(pts)
        d = self.distance_um[row, col]
        slack = self.SLACK_CELLS * self.cell_um
        return np.minimum(d - slack, border), np.minimum(d + slack, border)

    def _border(self, pts: np.ndarray) -> np.ndarray:
        x, y = pts[..., 0], pts[..., 1]
        return np.minimum(np.minimum(x, self.width_um - x), np.minimum(y, self.height_um - y))

    def _cells(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ij = (pts * (1.0 / self.cell_um)).astype(np.intp)
        np.maximum(ij, 0, out=ij)
        np.minimum(ij, (self.shape[1] - 1, self.shape[0] - 1), out=ij)
        return ij[..., 1], ij[..., 0]

    @functools.lru_cache(maxsize=8)  # noqa: B019 - one map per workspace, a few buffer sizes
    def verdicts(self, thr: float) -> np.ndarray:
        """Per pixel, for a buffer ``thr``: 1 where every point is proven to keep it from the walls, -1 where
        every point is proven to violate it, 0 where the raster cannot tell."""
        slack = self.SLACK_CELLS * self.cell_um
        out = np.zeros(self.shape, np.int8)
        if self.empty:
            out[:] = 1
            return out
        out[self.distance_um - slack >= thr] = 1
        out[self.distance_um + slack < thr] = -1
        return out

    def points_verdict(self, pts: np.ndarray, thr: float) -> tuple[np.ndarray, np.ndarray]:
        """For points inside the arena: which are proven valid (clearance >= thr) and proven invalid."""
        v = self.verdicts(thr)[self._cells(pts)]
        near_border = self._border(pts) < thr
        return (v > 0) & ~near_border, (v < 0) | near_border

    def first_blocked(self, p: np.ndarray, q: np.ndarray, thr: float, samples: int = PROBES) -> np.ndarray:
        """For segments with both ends inside the arena, the least fraction ``i / samples`` (i = 1 ..
        samples) at which the point ``p + i / samples (q - p)`` is proven to lie within the buffer; inf where
        none is: every part of a segment from p that reaches that point violates the buffer."""
        t = np.arange(1, samples + 1) / samples
        pts = p[:, None, :] + (q - p)[:, None, :] * t[None, :, None]
        hit = (self.verdicts(thr)[self._cells(pts)] < 0) | (self._border(pts) < thr)
        return np.where(hit.any(axis=1), t[np.argmax(hit, axis=1)], np.inf)


class Workspace:
    """The walls and border of one world with vectorised, exact validity and clearance queries."""

    def __init__(self, walls: Sequence[np.ndarray], size_um: tuple[float, float]) -> None:
        self.width_um, self.height_um = float(size_um[0]), float(size_um[1])
        polys = [shapely.make_valid(shapely.Polygon(np.asarray(w, float))) for w in walls if len(w) >= 3]
        self.walls = shapely.union_all(polys) if polys else shapely.Polygon()
        big = 1e3 * max(self.width_um, self.height_um, 1.0)  # beyond any coordinate a planner produces
        frame = shapely.box(-big, -big, self.width_um + big, self.height_um + big).difference(
            shapely.box(0.0, 0.0, self.width_um, self.height_um))
        #: Walls plus a thick frame around the arena: the distance to it is the clearance.
        self.obstacle = shapely.union_all([self.walls, frame])
        shapely.prepare(self.obstacle)

    @functools.cached_property
    def clearance_map(self) -> ClearanceMap:
        """The raster bounds that settle most validity queries without GEOS (built on first use)."""
        return ClearanceMap(self.walls, self.width_um, self.height_um)

    @classmethod
    def from_world(cls, world: object) -> Workspace:
        """The workspace of a :class:`swarmbus.world.World`."""
        return cls(world.walls, world.size_um)  # type: ignore[attr-defined]

    def _inside(self, pts: np.ndarray) -> np.ndarray:
        return ((pts[..., 0] >= 0) & (pts[..., 0] <= self.width_um)
                & (pts[..., 1] >= 0) & (pts[..., 1] <= self.height_um))

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point to the nearest wall or the arena border; 0 inside a wall or outside."""
        pts = np.atleast_2d(np.asarray(points, float))
        out = shapely.distance(shapely.points(pts), self.obstacle)
        return np.where(self._inside(pts), out, 0.0)

    def points_valid(self, points: np.ndarray, sigma_um: float) -> np.ndarray:
        """True for each point whose clearance is at least ``sigma_um``."""
        pts = np.atleast_2d(np.asarray(points, float))
        thr = buffer_threshold(sigma_um)
        inside = self._inside(pts)
        ok, bad = self.clearance_map.points_verdict(pts, thr)
        ok &= inside
        open_ = np.flatnonzero(inside & ~ok & ~bad)  # near the buffer's edge: exact
        if len(open_):
            ok[open_] = ~shapely.dwithin(shapely.points(pts[open_]), self.obstacle, thr)
        return ok

    def segments_valid(self, p: np.ndarray, q: np.ndarray, sigma_um: float) -> np.ndarray:
        """True for each segment p[i]-q[i] that keeps at least ``sigma_um`` from every wall (exact); one GEOS
        call for the whole batch. A segment leaving the arena meets the frame around it, so it is invalid."""
        p = np.asarray(p, float).reshape(-1, 2)
        q = np.asarray(q, float).reshape(-1, 2)
        if len(p) != len(q):
            p, q = np.broadcast_arrays(p, q)
        if len(p) == 0:
            return np.zeros(0, bool)
        thr = buffer_threshold(sigma_um)
        if len(p) < RASTER_MIN:
            return self.segments_exact(p, q, sigma_um)
        ok = self._inside(p) & self._inside(q)  # the arena is convex
        idx = np.flatnonzero(ok)
        idx = idx[~np.isfinite(self.clearance_map.first_blocked(p[idx], q[idx], thr))]
        ok[:] = False
        ok[idx] = self.segments_exact(p[idx], q[idx], sigma_um)
        return ok

    def segments_exact(self, p: np.ndarray, q: np.ndarray, sigma_um: float) -> np.ndarray:
        """:meth:`segments_valid` by GEOS alone (one call for the batch), without the raster's screening."""
        if len(p) == 0:
            return np.zeros(0, bool)
        lines = shapely.linestrings(np.stack([p, q], axis=1))
        return ~shapely.dwithin(lines, self.obstacle, buffer_threshold(sigma_um))

    def blocked_beyond(self, p: np.ndarray, q: np.ndarray, sigma_um: float) -> np.ndarray:
        """For each segment p[i]-q[i] (both ends inside the arena), a fraction t (a multiple of 1 /
        :data:`PROBES`) such that every part p-(p + f (q - p)) with f >= t is proven to violate the buffer;
        inf where the raster proves nothing. Cheap; no GEOS call."""
        p = np.asarray(p, float).reshape(-1, 2)
        q = np.asarray(q, float).reshape(-1, 2)
        return self.clearance_map.first_blocked(p, q, buffer_threshold(sigma_um))

    def segment_valid(self, p: Sequence[float], q: Sequence[float], sigma_um: float) -> bool:
        """Whether one segment respects the buffer (the scalar fast path of :meth:`segments_valid`)."""
        px, py = float(p[0]), float(p[1])
        qx, qy = float(q[0]), float(q[1])
        w, h = self.width_um, self.height_um
        if not (0 <= px <= w and 0 <= py <= h and 0 <= qx <= w and 0 <= qy <= h):
            return False
        geom = shapely.Point(px, py) if (px, py) == (qx, qy) else shapely.LineString([(px, py), (qx, qy)])
        return not shapely.dwithin(geom, self.obstacle, buffer_threshold(sigma_um))

    def path_valid(self, points: np.ndarray, sigma_um: float) -> bool:
        """Whether every segment of a polyline respects the buffer."""
        pts = np.asarray(points, float)
        if len(pts) < 2:
            return bool(len(pts) == 1 and self.points_valid(pts, sigma_um)[0])
        return bool(self.segments_valid(pts[:-1], pts[1:], sigma_um).all())

    def path_clearance(self, points: np.ndarray) -> float:
        """The minimum distance of a polyline to any wall or the border (exact)."""
        pts = np.asarray(points, float)
        if len(pts) == 0:
            return 0.0
        if not self._inside(pts).all():
            return 0.0
        geom = shapely.points(pts[0]) if len(pts) == 1 else shapely.linestrings(pts)
        return float(shapely.distance(geom, self.obstacle))

    @functools.lru_cache(maxsize=8)  # noqa: B019 - one workspace per world, a few buffer sizes
    def free_region(self, sigma_um: float, quad_segs: int = 16) -> shapely.Geometry:
        """The buffered configuration space: points at least ``sigma_um`` from walls and border.

        Round buffer corners are replaced by polygons that circumscribe the true arcs (each chord is tangent
        to the circle of radius sigma_h), so every point of the region truly keeps the buffer, and the shortest
        path around a corner is longer than the true one by at most a factor tan(x) / x with
        x = pi / (4 quad_segs) on the arc parts (0.08 % at the default 16 segments per quarter circle).
        """
        sigma = float(sigma_um)
        arena = shapely.box(sigma, sigma, self.width_um - sigma, self.height_um - sigma)
        if sigma <= 0:
            free = arena.difference(self.walls)
        else:
            # GEOS splits an arc of angle a into round(a / q) equal chords (q = pi / 2 / quad_segs), so a chord
            # may span up to 1.5 q; with 1.5x the segments every chord spans at most q, and its midpoint, at
            # radius * cos(q / 2), keeps sigma
            radius = sigma / math.cos(math.pi / (4 * quad_segs))
            free = arena.difference(self.walls.buffer(radius, quad_segs=math.ceil(1.5 * quad_segs)))
        return free

    @functools.cached_property
    def convex_corners(self) -> np.ndarray:
        """Convex wall corners as rows ``(x, y, phi_in, turn)``: the buffer arc around a corner starts at the
        outward normal angle ``phi_in`` and turns counter-clockwise by ``turn`` radians."""
        rows: list[np.ndarray] = []
        for poly in getattr(self.walls, "geoms", [self.walls]):
            if poly.is_empty or poly.geom_type != "Polygon":
                continue
            poly = orient(poly, 1.0)
            for ring in (poly.exterior, *poly.interiors):
                pts = np.asarray(ring.coords)[:-1]
                if len(pts) < 3:
                    continue
                d_in = pts - np.roll(pts, 1, axis=0)
                d_out = np.roll(pts, -1, axis=0) - pts
                cross = d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0]
                dot = (d_in * d_out).sum(axis=1)
                turn = np.arctan2(cross, dot)
                phi_in = np.arctan2(-d_in[:, 0], d_in[:, 1])  # outward normal of the incoming edge
                keep = turn > 1e-9
                rows.append(np.column_stack([pts[keep], phi_in[keep], turn[keep]]))
        return np.concatenate(rows) if rows else np.zeros((0, 4))

    def corners_near(self, points: np.ndarray, dist_um: float) -> np.ndarray:
        """The convex wall corners (x, y) within ``dist_um`` of any of ``points``."""
        corners = self.convex_corners[:, :2]
        pts = np.asarray(points, float).reshape(-1, 2)
        if len(corners) == 0 or len(pts) == 0:
            return np.zeros((0, 2))
        d2 = ((corners[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2).min(axis=1)
        return corners[d2 <= dist_um * dist_um]

    def snap(self, point: Sequence[float], sigma_um: float) -> np.ndarray | None:
        """The nearest point that respects the buffer: ``point`` itself if valid, else a point on the buffer's
        edge; None when no free point exists or the way there crosses a wall."""
        p = np.asarray(point, float)
        if self.points_valid(p, sigma_um)[0]:
            return p
        free = self.free_region(max(sigma_um, 0.0) + 1e-3, 64)
        if free.is_empty:
            return None
        _, nearest = shapely.ops.nearest_points(shapely.Point(p), free)
        q = np.array([nearest.x, nearest.y])
        if not self.points_valid(q, sigma_um)[0]:
            return None
        # the connector may enter the buffer but must not touch a wall
        if np.linalg.norm(q - p) > 0 and self._inside(p) and not self.segment_valid(p, q, 0.0):
            return None
        return q

