"""ORRT*, the paper's Algorithm 1, as pure functions over numpy arrays (Section II-A, Fig. 1).

Every step of Algorithm 1 is a function of its own: :func:`collision_buffer_layer` (eq. 1), :class:`Sampler`
(Sample), :func:`nearest`, :func:`steer`, :func:`collision_check`, :func:`near_area`, :func:`choose_parent`,
:func:`insert_node`, :func:`rewire`, and after the tree reaches the goal :func:`tree_roadmap` (HomotopyChoice,
beyond the paper, over the :func:`informed_corner_nodes`), :func:`triangle_inequality`
(eqs. 2-3), :func:`biased_sampling`, :func:`triangle_inequality_layers` (TriangleInequality over the biased
nodes) and :func:`smoothing`, followed by a final exact collision check of the smoothed path.
:func:`grow_tree` runs the loop (batching the geometry of several samples without changing the tree, and
past K iterations without a path exploring with a coarser sample spacing, :func:`explore_spacing`),
:func:`postprocess` the steps after it, and :func:`orrt_star` both in the paper's order; each
post-processing step can be switched off. :func:`orrt_star_warm` replans from the previous cycle's path
(its :func:`corner_vertices`) instead of a new tree, for live replanning against moving targets.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .geometry import Workspace, blocked_by_points, path_length
from .visgraph import tangent_at


def collision_buffer_layer(c_h: float, l_s_um: float) -> float:
    """Thickness of the collision buffer layer, sigma_h = c_h * l_s / 2 (eq. 1)."""
    return c_h * l_s_um / 2.0


@dataclass
class Tree:
    """An RRT* tree in preallocated arrays: node positions, parent index (-1 at the root), cost-to-come."""

    nodes: np.ndarray
    parent: np.ndarray
    cost: np.ndarray
    children: list[list[int]] = field(default_factory=list)
    n: int = 0
    goal_index: int = -1

    def path_to(self, index: int) -> np.ndarray:
        """The node positions from the root to ``index``."""
        out = []
        while index >= 0:
            out.append(self.nodes[index])
            index = int(self.parent[index])
        return np.array(out[::-1])


def init_tree(root: np.ndarray, capacity: int) -> Tree:
    """InitTree and InsertNode(xi_s): a tree holding only the root."""
    tree = Tree(np.zeros((capacity, 2)), np.full(capacity, -1, int), np.zeros(capacity))
    insert_node(tree, np.asarray(root, float), -1)
    return tree


def insert_node(tree: Tree, point: np.ndarray, parent: int) -> int:
    """InsertNode: add ``point`` below ``parent`` and return its index."""
    if tree.n == len(tree.nodes):
        grow = max(16, tree.n)
        tree.nodes = np.concatenate([tree.nodes, np.zeros((grow, 2))])
        tree.parent = np.concatenate([tree.parent, np.full(grow, -1, int)])
        tree.cost = np.concatenate([tree.cost, np.zeros(grow)])
    i = tree.n
    tree.nodes[i] = point
    tree.parent[i] = parent
    tree.cost[i] = 0.0 if parent < 0 else tree.cost[parent] + float(np.linalg.norm(point - tree.nodes[parent]))
    tree.children.append([])
    if parent >= 0:
        tree.children[parent].append(i)
    tree.n += 1
    return i


class Sampler:
    """Sample(k): the k-th random node of the obstacle-free space (outside the buffer), seeded.

    The first ``len(hint)`` samples are the points of a hint (such as an earlier path), so the tree regrows
    along it; otherwise the goal is returned with probability ``goal_bias`` and a uniform free point else.
    The coin flips and the free points come from two streams of their own, drawn and validated in
    vectorised blocks, so sample k is the same however many samples are asked for at once (:meth:`many`).
    """

    def __init__(self, ws: Workspace, sigma_um: float, goal: np.ndarray, rng: np.random.Generator,
                 goal_bias: float, hint: np.ndarray | None = None, batch: int = 256) -> None:
        self.ws, self.sigma, self.goal = ws, sigma_um, np.asarray(goal, float)
        self.goal_bias, self.batch = goal_bias, batch
        self.hint = np.zeros((0, 2)) if hint is None else np.asarray(hint, float).reshape(-1, 2)
        self._coin_rng, self._point_rng = (np.random.default_rng(int(s)) for s in rng.integers(2**63, size=2))
        self._coins = np.zeros(0)
        self._pool = np.zeros((0, 2))
        self._exhausted = False  # no free point found in 64 blocks: the free space is (almost) empty
        lo = min(sigma_um, ws.width_um / 2, ws.height_um / 2)
        self._lo = np.array([lo, lo])
        self._hi = np.array([ws.width_um - lo, ws.height_um - lo])
        self._next = 1  # the k of the next sample

    def __call__(self, k: int) -> np.ndarray:
        return self.many(k, 1)[0]

    def many(self, k: int, count: int) -> np.ndarray:
        """Samples k .. k + count - 1 (asked for in order: each k once, from 1 on), shape (count, 2)."""
        if k != self._next:
            raise ValueError(f"Sampler: sample {k} asked for, {self._next} expected next")
        self._next = k + count
        out = np.empty((count, 2))
        from_hint = max(0, min(count, len(self.hint) - k + 1))
        out[:from_hint] = self.hint[k - 1:k - 1 + from_hint]
        rest = count - from_hint
        if rest == 0:
            return out
        while len(self._coins) < rest:
            self._coins = np.concatenate([self._coins, self._coin_rng.random(self.batch)])
        goal = self._coins[:rest] < self.goal_bias
        self._coins = self._coins[rest:]
        free = int((~goal).sum())
        for _ in range(64):
            if len(self._pool) >= free or self._exhausted:
                break
            pts = self._point_rng.uniform(self._lo, self._hi, size=(self.batch, 2))
            pts = pts[self.ws.points_valid(pts, self.sigma)]
            self._exhausted = len(pts) == 0 and len(self._pool) == 0
            self._pool = np.concatenate([self._pool, pts])
        take = min(free, len(self._pool))
        drawn = np.broadcast_to(self.goal, (rest, 2)).copy()
        idx = np.flatnonzero(~goal)[:take]  # without free points the goal is returned instead
        drawn[idx] = self._pool[:take]
        self._pool = self._pool[take:]
        out[from_hint:] = drawn
        return out


def nearest(tree: Tree, x_rand: np.ndarray) -> int:
    """Nearest: the index of the tree node closest to ``x_rand``."""
    d2 = ((tree.nodes[:tree.n] - x_rand) ** 2).sum(axis=1)
    return int(np.argmin(d2))


def steer(x_rand: np.ndarray, x_near: np.ndarray, step_um: float) -> np.ndarray:
    """Steer: from ``x_near`` towards ``x_rand`` by at most ``step_um``."""
    d = x_rand - x_near
    dist = float(np.hypot(d[0], d[1]))
    if dist <= step_um:
        return np.array(x_rand, float)
    return x_near + d * (step_um / dist)


#: Fractions of a blocked Steer step that CollisionCheck tries, longest first.
STEER_FRACTIONS = np.array([1.0, 0.5, 0.25])


def collision_check(ws: Workspace, a: np.ndarray, b: np.ndarray, sigma_um: float) -> bool:
    """CollisionCheck: True when the segment a-b keeps the buffer to every wall (exact, not sampled)."""
    return ws.segment_valid(a, b, sigma_um)


def collision_check_partial(ws: Workspace, x_near: np.ndarray, x_new: np.ndarray,
                            sigma_um: float) -> np.ndarray | None:
    """CollisionCheck of a Steer step that keeps its longest collision-free part among
    :data:`STEER_FRACTIONS` (one batched exact check), so a step that ends in a wall's buffer still grows
    the tree; None when even the shortest part collides."""
    ends = x_near + (x_new - x_near) * STEER_FRACTIONS[:, None]
    ok = ws.segments_valid(np.broadcast_to(x_near, ends.shape), ends, sigma_um)
    return ends[int(np.argmax(ok))] if ok.any() else None


def nearest_many(tree: Tree, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest for a batch of samples at once: for each, the index :func:`nearest` returns, and the squared
    distance to it."""
    nodes = tree.nodes[:tree.n]
    d2 = ((samples[:, None, :] - nodes[None, :, :]) ** 2).sum(axis=2)
    i = d2.argmin(axis=1)
    return i, d2[np.arange(len(samples)), i]


def steer_many(x_rand: np.ndarray, x_near: np.ndarray, step_um: float) -> np.ndarray:
    """Steer for a batch of (sample, nearest node) pairs, row by row equal to :func:`steer`."""
    d = x_rand - x_near
    dist = np.hypot(d[:, 0], d[:, 1])
    scale = step_um / np.where(dist > step_um, dist, 1.0)
    return np.where((dist <= step_um)[:, None], x_rand, x_near + d * scale[:, None])


def collision_check_partial_many(ws: Workspace, x_near: np.ndarray, x_new: np.ndarray,
                                 sigma_um: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`collision_check_partial` for a batch of Steer steps: the kept end of each step and whether any
    part of it was collision-free.

    The parts are prefixes of one another, so a part is free only if every shorter one is, and blocked if a
    shorter one is: parts the raster proves blocked (:meth:`Workspace.blocked_beyond`) are never checked, and
    each round checks exactly (one batched GEOS call) only the longest part still open of each step whose
    longer parts failed."""
    n = len(x_near)
    ends = x_near[:, None, :] + (x_new - x_near)[:, None, :] * STEER_FRACTIONS[None, :, None]
    beyond = ws.blocked_beyond(x_near, x_new, sigma_um) if n else np.zeros(0)
    kept = np.full(n, -1)
    todo = np.arange(n)
    for f, frac in enumerate(STEER_FRACTIONS):
        check = todo[beyond[todo] > frac]  # a part reaching the proven-blocked point fails unchecked
        if len(check):
            ok = ws.segments_exact(x_near[check], ends[check, f], sigma_um)
            kept[check[ok]] = f
            todo = todo[kept[todo] < 0]
    free = kept >= 0
    return ends[np.arange(n), np.maximum(kept, 0)], free


def near_area(tree: Tree, x_new: np.ndarray, r_um: float) -> np.ndarray:
    """NearArea: indices of the tree nodes within radius ``r_um`` of ``x_new``."""
    d2 = ((tree.nodes[:tree.n] - x_new) ** 2).sum(axis=1)
    return np.flatnonzero(d2 <= r_um * r_um)


def choose_parent(tree: Tree, ws: Workspace, near_idx: np.ndarray, near_index: int, x_new: np.ndarray,
                  sigma_um: float) -> tuple[int, np.ndarray, np.ndarray]:
    """ChooseParent: the near node through which ``x_new`` is reached at the least cost.

    Returns the best parent, the visibility of each near node from ``x_new`` (1 visible, 0 blocked, -1 not
    checked) and the distances from each near node to ``x_new``. The nearest node is known to be visible
    (CollisionCheck), so the cost through it bounds the new node's cost from above, the cheapest cost through
    any near node from below: only nodes that could be a cheaper parent or that :func:`rewire` could improve
    are checked, in one batched exact check; the others cannot change either result.
    """
    dist = np.linalg.norm(tree.nodes[near_idx] - x_new, axis=1)
    cost = tree.cost[near_idx]
    is_nearest = near_idx == near_index
    through = cost + dist
    bound, lowest = float(through[is_nearest][0]), float(through.min())  # the new node's cost lies between
    check = ((through < bound) | (lowest + dist < cost - 1e-9)) & ~is_nearest
    visible = np.full(len(near_idx), -1, np.int8)
    visible[is_nearest] = 1
    if check.any():
        ends = np.broadcast_to(x_new, (int(check.sum()), 2))
        visible[check] = ws.segments_valid(tree.nodes[near_idx[check]], ends, sigma_um)
    total = np.where(visible == 1, through, np.inf)
    return int(near_idx[int(np.argmin(total))]), visible, dist


def rewire(tree: Tree, near_idx: np.ndarray, visible: np.ndarray, dist: np.ndarray, new_index: int,
           ws: Workspace | None = None, sigma_um: float = 0.0) -> int:
    """Rewire: reparent every near node that is reached more cheaply through the new node; returns how many.

    ``visible`` comes from :func:`choose_parent`; nodes it did not check are checked here (exactly) only if
    going through the new node would make them cheaper."""
    through = tree.cost[new_index] + dist
    better = (through < tree.cost[near_idx] - 1e-9) & (near_idx != tree.parent[new_index]) & (visible != 0)
    better &= near_idx != new_index
    unknown = np.flatnonzero(better & (visible < 0))
    if len(unknown):  # one batched exact check for every candidate ChooseParent did not look at
        if ws is None:
            better[unknown] = False
        else:
            ends = np.broadcast_to(tree.nodes[new_index], (len(unknown), 2))
            better[unknown] = ws.segments_valid(tree.nodes[near_idx[unknown]], ends, sigma_um)
    count = 0
    for k in np.flatnonzero(better):
        i, c = int(near_idx[k]), float(through[k])
        if _is_ancestor(tree, i, new_index):
            continue
        old = int(tree.parent[i])
        if old >= 0:
            tree.children[old].remove(i)
        tree.parent[i] = new_index
        tree.children[new_index].append(i)
        delta = tree.cost[i] - c
        stack = [i]
        while stack:
            j = stack.pop()
            tree.cost[j] -= delta
            stack.extend(tree.children[j])
        count += 1
    return count


def _is_ancestor(tree: Tree, a: int, b: int) -> bool:
    while b >= 0:
        if b == a:
            return True
        b = int(tree.parent[b])
    return False


#: Batches of at least this many node pairs are first screened by :func:`blocked_by_points`.
SCREEN_MIN = 64


def shortest_over_nodes(ws: Workspace, nodes: np.ndarray, pairs: np.ndarray, sigma_um: float,
                        src: int, dst: int, blockers: np.ndarray | None = None) -> np.ndarray | None:
    """The shortest polyline from ``nodes[src]`` to ``nodes[dst]`` over the collision-free ``pairs`` of nodes
    (one batched exact check, then Dijkstra); None when they are not connected. Pairs passing within the
    buffer of one of ``blockers`` (wall corners) nearest their ends are dropped first without the exact
    check."""
    if len(pairs) == 0:
        return None
    a, b = nodes[pairs[:, 0]], nodes[pairs[:, 1]]
    if blockers is not None and len(blockers) and len(pairs) >= SCREEN_MIN:
        # a side that cuts a corner's buffer mostly cuts one of the corners nearest its two ends
        k = min(2, len(blockers))
        d2 = ((nodes[:, None, :] - blockers[None, :, :]) ** 2).sum(axis=2)
        near = np.argpartition(d2, k - 1, axis=1)[:, :k]
        own = blockers[np.concatenate([near[pairs[:, 0]], near[pairs[:, 1]]], axis=1)]
        ok = ~blocked_by_points(a, b, own, sigma_um)
        idx = np.flatnonzero(ok)
        ok[idx] = ws.segments_valid(a[idx], b[idx], sigma_um)
    else:
        ok = ws.segments_valid(a, b, sigma_um)
    e = pairs[ok]
    w = np.linalg.norm(nodes[e[:, 0]] - nodes[e[:, 1]], axis=1) + 1e-12
    n = len(nodes)
    graph = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=src, return_predecessors=True)
    if not np.isfinite(dist[dst]):
        return None
    order = [dst]
    while order[-1] != src:
        order.append(int(pred[order[-1]]))
    return nodes[order[::-1]]


def triangle_inequality(ws: Workspace, points: np.ndarray, sigma_um: float, window: int = 48,
                        greedy_above: int = 128) -> np.ndarray:
    """TriangleInequality (eqs. 2-3): replace two sides xi_1-xi_2-xi_3 by the third side xi_1-xi_3 wherever it
    is collision-free. A path of more than ``greedy_above`` nodes is first thinned by a greedy pass that jumps
    from each node to the farthest visible node among the next ``window`` (one batched check per jump); the
    shortest path over every visible pair of the remaining nodes then gives the shortest path through a
    subsequence of them."""
    pts = np.asarray(points, float)
    if len(pts) <= 2:
        return pts
    if len(pts) > greedy_above:
        keep, i = [0], 0
        while i < len(pts) - 1:
            j = np.arange(i + 1, min(i + window, len(pts) - 1) + 1)
            ok = ws.segments_valid(np.broadcast_to(pts[i], (len(j), 2)), pts[j], sigma_um)
            ok[0] = True  # consecutive path nodes see each other
            i = int(j[np.flatnonzero(ok)[-1]])
            keep.append(i)
        pts = pts[keep]
        if len(pts) <= 2:
            return pts
    i, j = np.triu_indices(len(pts), k=1)
    blockers = ws.corners_near(pts, 1.5 * sigma_um)
    out = shortest_over_nodes(ws, pts, np.column_stack([i, j]), sigma_um, 0, len(pts) - 1, blockers)
    return pts if out is None else out


def corner_arc(corner: np.ndarray, sigma_um: float, gap_um: float) -> np.ndarray:
    """Points on the buffer's edge around one convex wall corner ``(x, y, phi_in, turn)``, at distance
    sigma_h + gap, spaced so that the chord between neighbours stays outside the buffer."""
    x, y, phi_in, turn = corner
    rho = sigma_um + gap_um
    step = min(2.0 * math.acos(min(sigma_um / rho, 1.0)), math.pi / 8)
    n = max(2, math.ceil(turn / step) + 1)
    phi = phi_in + turn * np.linspace(0.0, 1.0, n)
    return np.column_stack([x + rho * np.cos(phi), y + rho * np.sin(phi)])


def corner_arc_neighbours(corner: np.ndarray, sigma_um: float, gap_um: float) -> tuple[np.ndarray, np.ndarray]:
    """The neighbours of each point of :func:`corner_arc` along the buffer's edge, ``(previous, next)``: the
    arc's points either side, and beyond its ends a point along the wall edge the arc joins. A shortest route
    bends at an arc point only along a line that leaves both neighbours on one side (a tangent,
    :func:`swarmbus_plugins.planners.visgraph.tangent_at`)."""
    pts = corner_arc(corner, sigma_um, gap_um)
    _, _, phi_in, turn = corner
    phi_out = phi_in + turn
    chord = max(float(np.linalg.norm(pts[1] - pts[0])), 1e-6)
    before = pts[0] - chord * np.array([-math.sin(phi_in), math.cos(phi_in)])  # back along the incoming edge
    after = pts[-1] + chord * np.array([-math.sin(phi_out), math.cos(phi_out)])  # on along the outgoing edge
    return np.concatenate([before[None, :], pts[:-1]]), np.concatenate([pts[1:], after[None, :]])


def biased_sampling(ws: Workspace, points: np.ndarray, sigma_um: float, radius_um: float, gap_um: float,
                    max_corners: int = 2) -> list[np.ndarray]:
    """BiasedSampling: nodes as close to the walls as the buffer allows, near each bend of the path.

    For every interior path node the nearest (up to ``max_corners``) convex wall corners within
    sigma_h + ``radius_um`` contribute points on their buffer arc (:func:`corner_arc`). Returns one layer of
    nodes per path node (the path node first, then its valid biased nodes).
    """
    pts = np.asarray(points, float)
    corners = ws.convex_corners
    inner = pts[1:-1]
    chosen: list[list[int]] = [[] for _ in inner]
    if len(corners) and len(inner) and max_corners > 0:
        d = np.linalg.norm(inner[:, None, :] - corners[None, :, :2], axis=2)
        for k, row in enumerate(d):
            close = np.flatnonzero(row <= sigma_um + radius_um)
            chosen[k] = [int(c) for c in close[np.argsort(row[close], kind="stable")][:max_corners]]
    used = sorted({c for cs in chosen for c in cs})
    arcs = {c: corner_arc(corners[c], sigma_um, gap_um) for c in used}
    if used:  # one exact check for the points of every arc
        flat = np.concatenate([arcs[c] for c in used])
        ok = np.split(ws.points_valid(flat, sigma_um), np.cumsum([len(arcs[c]) for c in used])[:-1])
        arcs = {c: arcs[c][m] for c, m in zip(used, ok, strict=True)}
    layers = [pts[:1]]
    for v, cs in zip(inner, chosen, strict=True):
        layers.append(np.concatenate([v[None, :], *(arcs[c] for c in cs)]))
    layers.append(pts[-1:])
    return layers


def layer_pairs(sizes: Sequence[int], window: int, end_window: int = 0) -> np.ndarray:
    """The node pairs (i < j) of :func:`shortest_through_layers` over layers of the given sizes, numbered
    consecutively: each node with the later nodes of its own and the next ``window`` layers, the first and
    the last node with every node of the ``end_window`` layers after or before them."""
    bounds = np.cumsum([0, *sizes])
    last = len(sizes) - 1
    layer = np.repeat(np.arange(len(sizes)), sizes)
    i = np.arange(bounds[-1])
    hi = bounds[np.minimum(layer + window, last) + 1]  # exclusive end of each node's partners
    counts = hi - i - 1
    ia = np.repeat(i, counts)
    ib = ia + 1 + np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    pairs = [np.column_stack([ia, ib])]
    if end_window > window:
        first_far = np.arange(bounds[min(window + 1, last)], bounds[min(end_window, last) + 1])
        last_far = np.arange(bounds[max(last - end_window, 0)], bounds[max(last - window, 0)])
        pairs.append(np.column_stack([np.zeros(len(first_far), int), first_far]))
        pairs.append(np.column_stack([last_far, np.full(len(last_far), bounds[-1] - 1)]))
    return np.concatenate(pairs)


def shortest_through_layers(ws: Workspace, layers: list[np.ndarray], sigma_um: float, window: int = 2,
                            end_window: int = 0) -> np.ndarray | None:
    """The shortest collision-free path from the first layer's node to the last layer's node, where a node
    may connect to any node of its own layer and of the next ``window`` layers, and the first and last node
    to any node of the ``end_window`` layers after or before them (:func:`layer_pairs`); None when there is
    none. A node listed in several layers (the arc of a corner near two path nodes) is one node with the
    connections of all its copies, and each distinct pair is checked once."""
    nodes = np.concatenate(layers)
    pairs = layer_pairs([len(layer) for layer in layers], window, end_window)
    uniq, inverse = np.unique(nodes, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    src, dst = int(inverse[0]), int(inverse[-1])
    p = np.sort(inverse[pairs], axis=1)
    n = len(uniq)
    code = np.unique(p[p[:, 0] != p[:, 1]] @ np.array([n, 1]))
    return shortest_over_nodes(ws, uniq, np.column_stack([code // n, code % n]), sigma_um, src, dst,
                               ws.corners_near(uniq, 1.5 * sigma_um))


def triangle_inequality_layers(ws: Workspace, layers: list[np.ndarray], sigma_um: float,
                               window: int = 2) -> np.ndarray:
    """TriangleInequality over the biased nodes: the shortest path through the layers of
    :func:`biased_sampling` (:func:`shortest_through_layers`; the path's own sides are among the pairs, so
    the result is never longer than the path)."""
    out = shortest_through_layers(ws, layers, sigma_um, window)
    return np.concatenate([layer[:1] for layer in layers]) if out is None else out


def smoothing(ws: Workspace, points: np.ndarray, sigma_um: float, iterations: int, max_cut_um: float,
              fraction: float = 0.25) -> np.ndarray:
    """Smoothing: corner cutting (Chaikin) that replaces each interior node by two points on its sides, at
    ``fraction`` of each side and at most ``max_cut_um`` from the node, wherever the cut keeps the buffer;
    it softens sudden changes of direction and never lengthens the path."""
    pts = np.asarray(points, float)
    for _ in range(iterations):
        if len(pts) <= 2:
            break
        v, prev, nxt = pts[1:-1], pts[:-2], pts[2:]
        d_prev, d_next = prev - v, nxt - v
        l_prev = np.linalg.norm(d_prev, axis=1, keepdims=True)
        l_next = np.linalg.norm(d_next, axis=1, keepdims=True)
        a = v + d_prev * np.minimum(fraction, max_cut_um / np.maximum(l_prev, 1e-12))
        b = v + d_next * np.minimum(fraction, max_cut_um / np.maximum(l_next, 1e-12))
        ok = ws.segments_valid(a, b, sigma_um)
        out = [pts[:1]]
        for k in range(len(v)):
            out.append(np.stack([a[k], b[k]]) if ok[k] else v[k][None, :])
        out.append(pts[-1:])
        new = np.concatenate(out)
        if len(new) == len(pts):
            break
        pts = new
    return pts


@dataclass
class ORRTResult:
    """The outcome of one ORRT* query: the final path and the figures of every stage."""

    points: np.ndarray
    success: bool
    tree_size: int
    iterations: int
    #: Path length after each stage that ran: rrt, triangle, biased, smoothing.
    stage_lengths: dict[str, float]
    postprocess_time_s: float = 0.0


def grow_tree(ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, rng: np.random.Generator, *,
              K: int, K_max: int, r: float, step_um: float, goal_bias: float, hint: np.ndarray | None = None,
              lookahead: int = 16, min_spacing_um: float = 0.0,
              explore_spacing_um: float | None = None) -> tuple[Tree, int]:
    """Algorithm 1's loop: Sample, Nearest, Steer, CollisionCheck, NearArea, ChooseParent, InsertNode and
    Rewire for ``K`` iterations (and on up to ``K_max`` while the goal is not in the tree); returns the tree
    and the number of iterations.

    A sample closer than ``min_spacing_um`` to its nearest node (other than the goal) is dropped: it would
    only thicken the tree where it already is. Past the ``K`` iterations, while the goal is not yet in the
    tree, the tree grows only to reach it (exploration): the spacing is then ``explore_spacing_um``
    (default :func:`explore_spacing`, a third of a Steer step), so that samples in explored corridors no
    longer cost a node each (in the hand-made mazes 60 % of the nodes); when :data:`EXPLORE_STALL`
    iterations pass without a new node, ``min_spacing_um`` holds again for the next few nodes.

    Samples do not depend on the tree, so ``lookahead`` of them are drawn at once and their Nearest, Steer
    and CollisionCheck run as one batch against the tree as it was (skipping those the spacing drops in any
    case); a sample whose nearest node changed because of a node inserted since is redone alone. The tree
    is therefore exactly the one the one-at-a-time loop grows (``lookahead = 1``), with far fewer calls into
    the geometry.
    """
    tree = init_tree(start, K + 2)
    sampler = Sampler(ws, sigma_um, goal, rng, goal_bias, hint)
    k = 0
    lookahead = max(1, int(lookahead))
    spacing2 = float(min_spacing_um) ** 2
    explore2 = float(explore_spacing(step_um, min_spacing_um) if explore_spacing_um is None
                     else max(explore_spacing_um, min_spacing_um)) ** 2
    stall, dense = 0, 0  # iterations since the tree last grew; nodes still to grow densely after a stall
    goal_blocked = -1  # the node whose Steer step towards the goal was last found blocked
    while k < K or (tree.goal_index < 0 and k < K_max):
        limit = K if tree.goal_index >= 0 or k < K else K_max
        count = min(lookahead, max(limit - k, 1))
        samples = sampler.many(k + 1, count)
        i_near, d2_near = nearest_many(tree, samples)
        steps = steer_many(samples, tree.nodes[i_near], step_um)
        goal_mask = (samples == goal).all(axis=1)
        # a sample within the spacing of its nearest node is dropped whatever nodes join later (they can only
        # be nearer), so its step is not checked; a batch begun exploring explores to its end
        drop2 = (explore2 if k >= K and tree.goal_index < 0 and not dense and stall + count < EXPLORE_STALL
                 else spacing2)
        # a goal sample whose nearest node is the one last blocked towards the goal is blocked again
        need = np.flatnonzero(((d2_near >= drop2) | goal_mask) & ~(goal_mask & (i_near == goal_blocked)))
        ends, free = steps.copy(), np.zeros(count, bool)
        if len(need):
            ends[need], free[need] = collision_check_partial_many(ws, tree.nodes[i_near[need]], steps[need], sigma_um)
        # per sample: whether it is the goal (never dropped), and whether its Steer step went nowhere
        is_goal = goal_mask.tolist()
        still = (steps == tree.nodes[i_near]).all(axis=1).tolist()
        free_l, d2_l, near_l = free.tolist(), d2_near.tolist(), i_near.tolist()
        changed = [False] * count
        for j in range(count):
            if k >= K and tree.goal_index >= 0:
                break
            k += 1
            i_j = near_l[j]
            stall += 1
            if stall > EXPLORE_STALL:
                dense = EXPLORE_DENSE_NODES
            exploring = k > K and tree.goal_index < 0 and not dense
            if d2_l[j] < (explore2 if exploring else spacing2) and not is_goal[j]:
                continue
            if is_goal[j] and i_j == goal_blocked:
                continue  # the same Steer step as last time, blocked
            if changed[j]:  # a node inserted since the batch is nearer: Steer and CollisionCheck again
                x_rand = samples[j]
                step = steer(x_rand, tree.nodes[i_j], step_um)
                part = collision_check_partial(ws, tree.nodes[i_j], step, sigma_um)
                if part is None or np.array_equal(step, tree.nodes[i_j]):
                    goal_blocked = i_j if is_goal[j] and part is None else goal_blocked
                    continue
                x_new = part
            elif not free_l[j] or still[j]:
                goal_blocked = i_j if is_goal[j] and not free_l[j] else goal_blocked
                continue
            else:
                x_new = ends[j]
            n_before = tree.n
            extend(tree, ws, goal, i_j, x_new, sigma_um, r)
            stall, dense = 0, max(dense - 1, 0)
            if j + 1 < count:  # Nearest of the later samples may now be one of the new nodes
                later = samples[j + 1:]
                for i_new in range(n_before, tree.n):
                    d2 = ((later - tree.nodes[i_new]) ** 2).sum(axis=1)
                    for m in np.flatnonzero(d2 < d2_near[j + 1:]).tolist():
                        jj = j + 1 + m
                        d2_near[jj], near_l[jj], d2_l[jj], changed[jj] = d2[m], i_new, float(d2[m]), True
    return tree, k


#: Iterations without a new node after which the exploration falls back to ``min_spacing_um`` for the next
#: :data:`EXPLORE_DENSE_NODES` nodes: where the only samples that extend the tree lie close to it, such as
#: around a corner of a corridor barely wider than the buffered swarm, the coarse spacing would stall it.
EXPLORE_STALL = 200
EXPLORE_DENSE_NODES = 4


def explore_spacing(step_um: float, min_spacing_um: float = 0.0) -> float:
    """The sample spacing of :func:`grow_tree`'s exploration (past K iterations without a path, beyond the
    paper): a third of a Steer step, and never less than ``min_spacing_um``."""
    return max(step_um / 3.0, min_spacing_um)


def extend(tree: Tree, ws: Workspace, goal: np.ndarray, i_near: int, x_new: np.ndarray, sigma_um: float,
           r: float) -> int:
    """One successful iteration after CollisionCheck: NearArea, ChooseParent, InsertNode, Rewire, and the
    goal joins the tree when ``x_new`` is the goal or sees it within ``r``; returns the new node's index."""
    near_idx = near_area(tree, x_new, r)
    if i_near not in near_idx:
        near_idx = np.append(near_idx, i_near)
    best, visible, dist = choose_parent(tree, ws, near_idx, i_near, x_new, sigma_um)
    i_new = insert_node(tree, x_new, best)
    rewire(tree, near_idx, visible, dist, i_new, ws, sigma_um)
    if tree.goal_index < 0:
        if np.array_equal(x_new, goal):
            tree.goal_index = i_new
        elif np.linalg.norm(goal - x_new) <= r and collision_check(ws, x_new, goal, sigma_um):
            tree.goal_index = insert_node(tree, goal, i_new)
    return i_new


def informed_corner_nodes(ws: Workspace, start: np.ndarray, goal: np.ndarray, c_best: float, sigma_um: float,
                          gap_um: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Informed BiasedSampling (beyond the paper): nodes on the buffer's edge around every convex wall corner
    inside the informed ellipse of the current best length ``c_best`` (the points ``p`` with
    ``|p - start| + |p - goal| <= c_best``: only there can a shorter route bend), that keep the buffer;
    returned with their neighbours along the buffer's edge (:func:`corner_arc_neighbours`) as
    ``(nodes, previous, next)``."""
    corners = ws.convex_corners
    empty = np.zeros((0, 2))
    if len(corners) == 0:
        return empty, empty, empty
    xy = corners[:, :2]
    inside = np.linalg.norm(xy - start, axis=1) + np.linalg.norm(xy - goal, axis=1) <= c_best + 2 * sigma_um
    if not inside.any():
        return empty, empty, empty
    pts = np.concatenate([corner_arc(c, sigma_um, gap_um) for c in corners[inside]])
    around = [corner_arc_neighbours(c, sigma_um, gap_um) for c in corners[inside]]
    prev = np.concatenate([a[0] for a in around])
    nxt = np.concatenate([a[1] for a in around])
    keep = np.linalg.norm(pts - start, axis=1) + np.linalg.norm(pts - goal, axis=1) <= c_best
    pts, prev, nxt = pts[keep], prev[keep], nxt[keep]
    if len(pts) == 0:
        return pts, prev, nxt
    keep = ws.points_valid(pts, sigma_um)
    return pts[keep], prev[keep], nxt[keep]


def tree_roadmap(ws: Workspace, tree: Tree, sigma_um: float, r: float, gap_um: float) -> np.ndarray:
    """HomotopyChoice (beyond the paper): the shortest route from the root to the goal over every
    collision-free pair within ``r`` of the tree's nodes and the :func:`informed_corner_nodes` of the tree's
    path, not only over the tree's edges.

    A tree offers one route to the goal, and which side of a wall it passes is decided by the order in which
    samples arrived (in rooms with several doors it is often the wrong door, in a spiral the gap instead of the
    way round). Nodes around the wall corners a shorter route could bend at, each linked to every other such
    node, to the start and the goal, and to the tree's nodes within ``r`` that it sees, let the route leave
    the tree wherever another door or side is shorter; the tree's own edges are among the pairs,
    so the result is never longer than the tree's path. One batched exact check, then Dijkstra."""
    route = tree.path_to(tree.goal_index)
    start, goal = tree.nodes[0], tree.nodes[tree.goal_index]
    extra, prev, nxt = informed_corner_nodes(ws, start, goal, path_length(route), sigma_um, gap_um)
    if len(extra) == 0:
        return route
    nodes = np.concatenate([tree.nodes[:tree.n], extra])
    # a corner node links to every other corner node, to the start and the goal, and to the tree's nodes
    # within r, along lines tangent to the buffer's edge at its corner ends (a shortest route bends at a
    # corner node only so: the reduced visibility graph); tree nodes link to each other by the tree's edges
    n, m = tree.n, len(extra)
    d2 = ((extra[:, None, :] - nodes[None, :n, :]) ** 2).sum(axis=2)
    near = d2 <= r * r
    near[:, [0, tree.goal_index]] = True
    ci, nj = np.nonzero(near)
    keep = tangent_at(extra[ci], prev[ci], nxt[ci], nodes[nj])
    ci, nj = ci[keep], nj[keep]
    cc_i, cc_j = np.triu_indices(m, k=1)
    keep = (tangent_at(extra[cc_i], prev[cc_i], nxt[cc_i], extra[cc_j])
            & tangent_at(extra[cc_j], prev[cc_j], nxt[cc_j], extra[cc_i]))
    cc_i, cc_j = cc_i[keep], cc_j[keep]
    edges = np.column_stack([np.arange(1, n), tree.parent[1:n]])
    pairs = np.concatenate([np.column_stack([ci + n, nj]), np.column_stack([cc_i + n, cc_j + n]), edges])
    out = shortest_over_nodes(ws, nodes, pairs, sigma_um, 0, tree.goal_index, ws.corners_near(nodes, 1.5 * sigma_um))
    return route if out is None or path_length(out) >= path_length(route) else out


def orrt_star(ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, rng: np.random.Generator,
              *, K: int, r: float, step_um: float, goal_bias: float = 0.05, K_max: int | None = None,
              triangle: bool = True, biased: bool = True, smooth: bool = True, bias_radius_um: float = 0.0,
              bias_gap_um: float = 0.0, bias_window: int = 2, smooth_iterations: int = 2,
              smooth_max_cut_um: float = 20.0, hint: np.ndarray | None = None, lookahead: int = 16,
              min_spacing_um: float = 0.0, homotopy: bool = True,
              explore_spacing_um: float | None = None) -> ORRTResult:
    """Algorithm 1 from ``start`` to ``goal`` (both valid points) in the buffered space of ``sigma_um``.

    The tree grows for ``K`` iterations (and on up to ``K_max`` while no path is found); the post-processing
    then runs on the tree's path to the goal. See :class:`swarmbus_plugins.planners.plugins.ORRTStar` for
    the parameters.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    K_max = max(K, K_max or K)
    if collision_check(ws, start, goal, sigma_um):  # the straight line is optimal: nothing to grow
        pts = np.stack([start, goal])
        length = path_length(pts)
        return ORRTResult(pts, True, 2, 0, {"rrt": length})
    tree, k = grow_tree(ws, start, goal, sigma_um, rng, K=K, K_max=K_max, r=r, step_um=step_um,
                        goal_bias=goal_bias, hint=hint, lookahead=lookahead, min_spacing_um=min_spacing_um,
                        explore_spacing_um=explore_spacing_um)
    if tree.goal_index < 0:
        return ORRTResult(np.stack([start]), False, tree.n, k, {})
    t0 = time.perf_counter()
    route = (tree_roadmap(ws, tree, sigma_um, r, bias_gap(sigma_um, bias_gap_um)) if homotopy
             else tree.path_to(tree.goal_index))
    pts, stages = postprocess(ws, route, sigma_um, r=r, triangle=triangle, biased=biased,
                              smooth=smooth, bias_radius_um=bias_radius_um, bias_gap_um=bias_gap_um,
                              bias_window=bias_window, smooth_iterations=smooth_iterations,
                              smooth_max_cut_um=smooth_max_cut_um)
    return ORRTResult(pts, True, tree.n, k, stages, time.perf_counter() - t0)


def bias_gap(sigma_um: float, bias_gap_um: float = 0.0) -> float:
    """The distance of biased nodes outside the buffer: ``bias_gap_um``, or 1 % of sigma_h (>= 0.5 um)."""
    return bias_gap_um if bias_gap_um > 0 else max(0.01 * sigma_um, 0.5)


def postprocess(ws: Workspace, points: np.ndarray, sigma_um: float, *, r: float, triangle: bool = True,
                biased: bool = True, smooth: bool = True, bias_radius_um: float = 0.0, bias_gap_um: float = 0.0,
                bias_window: int = 2, smooth_iterations: int = 2,
                smooth_max_cut_um: float = 20.0) -> tuple[np.ndarray, dict[str, float]]:
    """Algorithm 1 after the tree reached the goal: TriangleInequality, BiasedSampling with TriangleInequality
    again, Smoothing and its final collision check; returns the path and its length after each stage."""
    pts = np.asarray(points, float)
    stages = {"rrt": path_length(pts)}
    gap = bias_gap(sigma_um, bias_gap_um)
    radius = bias_radius_um if bias_radius_um > 0 else r
    if triangle:
        pts = triangle_inequality(ws, pts, sigma_um)
        stages["triangle"] = path_length(pts)
    if biased:
        layers = biased_sampling(ws, pts, sigma_um, radius, gap)
        pts = triangle_inequality_layers(ws, layers, sigma_um, bias_window)
        if triangle:
            pts = triangle_inequality(ws, pts, sigma_um)
        stages["biased"] = path_length(pts)
    checked = pts
    if smooth:
        pts = smoothing(ws, pts, sigma_um, smooth_iterations, smooth_max_cut_um)
        if not ws.path_valid(pts, sigma_um):  # the final re-check; never expected to fail
            pts = checked
        stages["smoothing"] = path_length(pts)
    return pts, stages


def corner_vertices(ws: Workspace, points: np.ndarray, sigma_um: float, tol_um: float) -> np.ndarray:
    """A path simplified to its corner vertices: of each run of consecutive interior vertices within
    sigma_h + ``tol_um`` of the same convex wall corner, the one closest to that corner (a dense path of
    arcs and smoothing cuts becomes one vertex per corner it bends around)."""
    pts = np.asarray(points, float)[1:-1]
    corners = ws.convex_corners[:, :2]
    if len(pts) == 0 or len(corners) == 0:
        return np.zeros((0, 2))
    d = np.linalg.norm(pts[:, None, :] - corners[None, :, :], axis=2)
    which = d.argmin(axis=1)
    close = d[np.arange(len(pts)), which] <= sigma_um + tol_um
    out: list[np.ndarray] = []
    run_corner, run_best, best_d = -1, -1, np.inf
    for i in range(len(pts)):
        c = int(which[i]) if close[i] else -1
        if c != run_corner:
            if run_corner >= 0:
                out.append(pts[run_best])
            run_corner, run_best, best_d = c, i, np.inf
        if c >= 0 and d[i, c] < best_d:
            run_best, best_d = i, d[i, c]
    if run_corner >= 0:
        out.append(pts[run_best])
    return np.array(out).reshape(-1, 2)


def orrt_star_warm(ws: Workspace, previous: np.ndarray, start: np.ndarray, goal: np.ndarray, sigma_um: float,
                   *, r: float, biased: bool = True, smooth: bool = True,
                   bias_radius_um: float = 0.0, bias_gap_um: float = 0.0, bias_window: int = 2,
                   smooth_iterations: int = 2, smooth_max_cut_um: float = 20.0,
                   slack: float = 0.02) -> ORRTResult | None:
    """A replan from the previous cycle's path instead of a new tree (the warm start).

    The previous path is simplified to its :func:`corner_vertices`, framed by the new start and goal;
    BiasedSampling places nodes on the buffer's edge around each of these corners, and the shortest
    collision-free path through them (:func:`shortest_through_layers`: each node sees the nodes of its own
    and the next corner, and the new start and goal those of the ``bias_window + 1`` nearest corners, so the
    start joins the first corner it sees and corners already passed drop out) is this TriangleInequality
    over the biased nodes; Smoothing follows as after a tree. (A second TriangleInequality pass, which after
    a tree removes the tree's detours, finds nothing to shorten here and is skipped.) Every side of the result is checked exactly. None
    (plan cold instead) when no such path exists or when it is longer than the previous path plus the
    moves of start and goal by more than ``slack`` (a sign that the route no longer fits).
    """
    t0 = time.perf_counter()
    prev = np.asarray(previous, float)
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    if collision_check(ws, start, goal, sigma_um):
        pts = np.stack([start, goal])
        return ORRTResult(pts, True, 2, 0, {"rrt": path_length(pts)})
    gap = bias_gap(sigma_um, bias_gap_um)
    verts = corner_vertices(ws, prev, sigma_um, max(0.1 * sigma_um, 4.0 * gap) + smooth_max_cut_um)
    skeleton = np.concatenate([start[None, :], verts, goal[None, :]])
    radius = bias_radius_um if bias_radius_um > 0 else r
    layers = biased_sampling(ws, skeleton, sigma_um, radius, gap, max_corners=1 if biased else 0)
    pts = shortest_through_layers(ws, layers, sigma_um, 1, bias_window + 1)
    if pts is None:
        return None
    stages = {"skeleton": path_length(skeleton), "biased": path_length(pts)}
    if smooth:
        smoothed = smoothing(ws, pts, sigma_um, smooth_iterations, smooth_max_cut_um)
        if ws.path_valid(smoothed, sigma_um):
            pts = smoothed
        stages["smoothing"] = path_length(pts)
    bound = path_length(prev) + float(np.linalg.norm(start - prev[0]) + np.linalg.norm(goal - prev[-1]))
    if path_length(pts) > bound * (1.0 + slack):
        return None
    return ORRTResult(pts, True, len(skeleton), 0, stages, time.perf_counter() - t0)
