"""The exact shortest path in the buffered configuration space: a visibility graph and Dijkstra.

The free region keeps sigma_h from every wall and the border (:meth:`Workspace.free_region`); its round
corners are circumscribing polygons, so the path found is feasible and at most 0.08 % longer on the arcs than
the true optimum at the default resolution. A shortest path bends only at reflex vertices of the free
region, and only along lines tangent to the region at both ends, so the graph holds those vertices and the
bitangent pairs that are collision-free.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry.polygon import orient

from .geometry import Workspace


def reflex_vertices(free: shapely.Geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reflex vertices of a free region (where an obstacle's corner bends into it) with each vertex's ring
    neighbours: ``(vertices, previous, next)``, all of shape (N, 2)."""
    verts, prevs, nexts = [], [], []
    for poly in getattr(free, "geoms", [free]):
        if poly.is_empty or poly.geom_type != "Polygon":
            continue
        poly = orient(poly, 1.0)  # free space on the left of every ring
        for ring in (poly.exterior, *poly.interiors):
            pts = np.asarray(ring.coords)[:-1]
            if len(pts) < 3:
                continue
            prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
            a, b = pts - prev, nxt - pts
            right_turn = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < 0
            verts.append(pts[right_turn])
            prevs.append(prev[right_turn])
            nexts.append(nxt[right_turn])
    if not verts:
        empty = np.zeros((0, 2))
        return empty, empty, empty
    return np.concatenate(verts), np.concatenate(prevs), np.concatenate(nexts)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def tangent_at(v: np.ndarray, prev: np.ndarray, nxt: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Whether the line from vertex ``v`` to ``other`` leaves both ring neighbours of ``v`` on one side, the
    condition for a shortest path to bend at ``v``; broadcasts over leading axes."""
    s1 = _cross(v, other, prev)
    s2 = _cross(v, other, nxt)
    return s1 * s2 >= -1e-9 * (np.abs(s1) + np.abs(s2) + 1.0)


@dataclass
class VisibilityGraph:
    """Reflex vertices of one buffered free region and the collision-free bitangent edges between them."""

    ws: Workspace
    sigma_um: float
    vertices: np.ndarray
    prev: np.ndarray
    next: np.ndarray
    edges: np.ndarray  # (M, 2) vertex index pairs
    free: shapely.Geometry

    @classmethod
    def build(cls, ws: Workspace, sigma_um: float, quad_segs: int = 16) -> VisibilityGraph:
        free = ws.free_region(sigma_um, quad_segs)
        v, p, n = reflex_vertices(free)
        # reflex vertices of the circumscribing polygon keep the buffer; drop the rare ones rounding moved in
        keep = ws.points_valid(v, sigma_um) if len(v) else np.zeros(0, bool)
        v, p, n = v[keep], p[keep], n[keep]
        i, j = np.triu_indices(len(v), k=1)
        ok = tangent_at(v[i], p[i], n[i], v[j]) & tangent_at(v[j], p[j], n[j], v[i])
        i, j = i[ok], j[ok]
        visible = ws.segments_valid(v[i], v[j], sigma_um) if len(i) else np.zeros(0, bool)
        return cls(ws, sigma_um, v, p, n, np.column_stack([i[visible], j[visible]]), free)

    def shortest_path(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The shortest collision-free polyline from ``start`` to ``goal`` (both valid points), or None."""
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        if self.ws.segment_valid(start, goal, self.sigma_um):
            return np.stack([start, goal])
        v, nv = self.vertices, len(self.vertices)
        if nv == 0:
            return None
        s_idx, g_idx = nv, nv + 1
        extra = []
        for idx, q in ((s_idx, start), (g_idx, goal)):
            cand = np.flatnonzero(tangent_at(v, self.prev, self.next, q[None, :]))
            ok = self.ws.segments_valid(np.broadcast_to(q, (len(cand), 2)), v[cand], self.sigma_um)
            extra.append(np.column_stack([np.full(ok.sum(), idx), cand[ok]]))
        edges = np.concatenate([self.edges, *extra])
        nodes = np.concatenate([v, start[None], goal[None]])
        w = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1) + 1e-12
        graph = coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(nv + 2, nv + 2)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=s_idx, return_predecessors=True)
        if not np.isfinite(dist[g_idx]):
            return None
        order = [g_idx]
        while order[-1] != s_idx:
            order.append(int(pred[order[-1]]))
        return nodes[order[::-1]]


@functools.lru_cache(maxsize=16)
def cached_graph(ws: Workspace, sigma_um: float, quad_segs: int) -> VisibilityGraph:
    """The visibility graph of a workspace and buffer, built once per process."""
    return VisibilityGraph.build(ws, sigma_um, quad_segs)
