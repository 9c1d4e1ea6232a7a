"""Travel distances for the swarm between any two points of a world, for selectors that reckon ahead.

A predictive selector asks thousands of "how far is it from here to where that target will be" questions
per cycle, which a planner cannot answer at that rate. :class:`TravelMap` answers them from a table built
once per world and buffer: the free cells of a coarse grid (clearance at least the collision buffer
sigma_h, so the swarm's centre fits, eq. 1), joined to their 16 neighbours (the 8 adjacent cells and the
knight's moves) wherever the segment keeps the buffer, and every pair's shortest distance over that graph
(Dijkstra from each cell). A point's distance to another is its offset to its nearest free cell, that
table entry, and the other's offset. The 16-neighbour graph overestimates a straight run by at most 2.7 %
(the worst direction between its move angles); the offsets add up to a cell's half diagonal at each end,
so goals within a few cells in plain sight get their straight distance instead.
It only has to rank intercepts, not to steer: the path the swarm follows comes from the planner.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import shortest_path

from swarmbus.config.world import World

_MOVES = [(1, 0), (0, 1), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]


class TravelMap:
    """All-pairs shortest travel distances over the buffered free space of ``world`` (see the module's doc).

    ``cell_um`` is the grid's pitch; it grows on large worlds so that at most ``max_cells`` free cells
    exist (the table has max_cells^2 entries).
    """

    def __init__(self, world: World, buffer_um: float, cell_um: float = 40.0, max_cells: int = 3000) -> None:
        self.world = world
        self.buffer_um = float(buffer_um)
        fine = self._fine = world.raster(5.0)
        #: Goals within this distance of the start in plain sight get the straight distance.
        self.sight_um = 4.0 * cell_um
        free_fraction = float((fine.clearance_um >= buffer_um).mean())
        area = world.width_um * world.height_um * max(free_fraction, 1e-6)
        self.cell_um = cell = max(float(cell_um), math.sqrt(area / max_cells))
        self.cols = max(1, int(math.ceil(world.width_um / cell)))
        self.rows = max(1, int(math.ceil(world.height_um / cell)))
        cx = (np.arange(self.cols) + 0.5) * cell
        cy = (np.arange(self.rows) + 0.5) * cell
        gx, gy = np.meshgrid(cx, cy)  # [row, col]: row 0 at y = cell / 2
        centres = np.stack([gx, gy], axis=-1)
        inside = (gx <= world.width_um) & (gy <= world.height_um)
        free = inside & (fine.clearance_at(centres) >= buffer_um)
        self.free = free
        self.node_of = -np.ones((self.rows, self.cols), dtype=np.int64)
        rr, cc = np.nonzero(free)
        self.node_of[rr, cc] = np.arange(len(rr))
        self.centres_um = centres[rr, cc]
        n = len(rr)
        rows_e, cols_e, w_e = [], [], []
        for dr, dc in _MOVES:
            r2, c2 = rr + dr, cc + dc
            ok = (r2 >= 0) & (r2 < self.rows) & (c2 >= 0) & (c2 < self.cols)
            a = np.nonzero(ok)[0]
            b_nodes = self.node_of[r2[a], c2[a]]
            keep = b_nodes >= 0
            a, b_nodes = a[keep], b_nodes[keep]
            pa, pb = self.centres_um[a], self.centres_um[b_nodes]
            seg_ok = np.ones(len(a), bool)
            for f in np.linspace(0.0, 1.0, 7)[1:-1]:
                seg_ok &= fine.clearance_at(pa + f * (pb - pa)) >= buffer_um
            rows_e.append(a[seg_ok])
            cols_e.append(b_nodes[seg_ok])
            w_e.append(np.full(int(seg_ok.sum()), cell * math.hypot(dr, dc)))
        graph = coo_matrix((np.concatenate(w_e), (np.concatenate(rows_e), np.concatenate(cols_e))),
                           shape=(n, n)).tocsr()
        self.table_um = (shortest_path(graph, method="D", directed=False).astype(np.float32)
                         if n else np.zeros((0, 0), np.float32))
        # Nearest free cell of every cell, for points in the buffer, in a wall or between cells.
        if n:
            _, idx = ndimage.distance_transform_edt(~free, return_indices=True)
            self._nearest = self.node_of[idx[0], idx[1]]
        else:
            self._nearest = self.node_of

    @property
    def cells(self) -> int:
        return len(self.centres_um)

    def nodes(self, xy_um: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The nearest free cell of each point (N, 2) and the point's distance to its centre (um)."""
        xy = np.atleast_2d(np.asarray(xy_um, dtype=float))
        c = np.clip((xy[:, 0] / self.cell_um).astype(int), 0, self.cols - 1)
        r = np.clip((xy[:, 1] / self.cell_um).astype(int), 0, self.rows - 1)
        node = self._nearest[r, c]
        off = np.hypot(*(xy - self.centres_um[node]).T) if self.cells else np.full(len(xy), np.inf)
        return node, off

    def distances(self, start_um: np.ndarray, goals_um: np.ndarray,
                  goal_nodes: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Travel distance (um) from one point to each of the goals (N, 2); inf where no buffered path exists.
        ``goal_nodes`` is ``nodes(goals_um)`` where the caller has it already (the same goals, many starts)."""
        if not self.cells:
            return np.full(len(np.atleast_2d(goals_um)), np.inf)
        start = np.asarray(start_um, dtype=float)
        goals = np.atleast_2d(np.asarray(goals_um, dtype=float))
        (s,), (s_off,) = self.nodes(start[None, :])
        g, g_off = goal_nodes if goal_nodes is not None else self.nodes(goals)
        out = self.table_um[s, g].astype(float) + s_off + g_off
        # Near goals in plain sight: the straight distance (the cell offsets would dominate there).
        euclid = np.hypot(*(goals - start).T)
        near = np.nonzero(euclid <= self.sight_um)[0]
        if len(near):
            f = np.linspace(0.0, 1.0, max(2, int(self.sight_um / (0.5 * self.cell_um)) + 1))
            pts = start + f[None, :, None] * (goals[near] - start)[:, None, :]
            seen = (self._fine.clearance_at(pts) >= self.buffer_um).all(axis=1)
            out[near[seen]] = euclid[near[seen]]
        return out

    def distance(self, a_um: np.ndarray, b_um: np.ndarray) -> float:
        """Travel distance (um) between two points."""
        return float(self.distances(a_um, np.asarray(b_um, dtype=float)[None, :])[0])
