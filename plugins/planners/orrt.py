"""ORRT*, the paper's Algorithm 1, as pure functions over numpy arrays (Section II-A, Fig. 1).

Every step of Algorithm 1 is a function of its own: :func:`collision_buffer_layer` (eq. 1), :class:`Sampler`
(Sample), :func:`nearest`, :func:`steer`, :func:`collision_check`, :func:`near_area`, :func:`choose_parent`,
:func:`insert_node`, :func:`rewire`, and after the tree reaches the goal :func:`triangle_inequality`
(eqs. 2-3), :func:`biased_sampling`, :func:`triangle_inequality` again over the biased nodes and
:func:`smoothing`, followed by a final exact collision check of the smoothed path. :func:`orrt_star` runs
them in the paper's order; each post-processing step can be switched off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .geometry import Workspace, path_length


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

    The first ``len(hint)`` samples are the points of a hint (the previous cycle's path), so the tree regrows
    along it; otherwise the goal is returned with probability ``goal_bias`` and a uniform free point else.
    Free points are drawn and validated in vectorised batches.
    """

    def __init__(self, ws: Workspace, sigma_um: float, goal: np.ndarray, rng: np.random.Generator,
                 goal_bias: float, hint: np.ndarray | None = None, batch: int = 256) -> None:
        self.ws, self.sigma, self.goal, self.rng = ws, sigma_um, np.asarray(goal, float), rng
        self.goal_bias, self.batch = goal_bias, batch
        self.hint = np.zeros((0, 2)) if hint is None else np.asarray(hint, float).reshape(-1, 2)
        self._pool = np.zeros((0, 2))
        lo = min(sigma_um, ws.width_um / 2, ws.height_um / 2)
        self._lo = np.array([lo, lo])
        self._hi = np.array([ws.width_um - lo, ws.height_um - lo])

    def __call__(self, k: int) -> np.ndarray:
        if k <= len(self.hint):
            return self.hint[k - 1]
        if self.rng.random() < self.goal_bias:
            return self.goal
        for _ in range(64):
            if len(self._pool):
                break
            pts = self.rng.uniform(self._lo, self._hi, size=(self.batch, 2))
            self._pool = pts[self.ws.points_valid(pts, self.sigma)]
        else:
            return self.goal
        point, self._pool = self._pool[0], self._pool[1:]
        return point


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


def near_area(tree: Tree, x_new: np.ndarray, r_um: float) -> np.ndarray:
    """NearArea: indices of the tree nodes within radius ``r_um`` of ``x_new``."""
    d2 = ((tree.nodes[:tree.n] - x_new) ** 2).sum(axis=1)
    return np.flatnonzero(d2 <= r_um * r_um)


def choose_parent(tree: Tree, ws: Workspace, near_idx: np.ndarray, near_index: int, x_new: np.ndarray,
                  sigma_um: float) -> tuple[int, np.ndarray, np.ndarray]:
    """ChooseParent: the near node through which ``x_new`` is reached at the least cost.

    Returns the best parent, whether each near node sees ``x_new`` (one batched exact check, reused by
    :func:`rewire`; 1 visible, 0 blocked) and the distances from each near node to ``x_new``.
    """
    dist = np.linalg.norm(tree.nodes[near_idx] - x_new, axis=1)
    others = near_idx != near_index  # the nearest node was already checked by CollisionCheck
    visible = np.ones(len(near_idx), np.int8)
    if others.any():
        ends = np.broadcast_to(x_new, (int(others.sum()), 2))
        visible[others] = ws.segments_valid(tree.nodes[near_idx[others]], ends, sigma_um)
    total = np.where(visible == 1, tree.cost[near_idx] + dist, np.inf)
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


def shortest_over_nodes(ws: Workspace, nodes: np.ndarray, pairs: np.ndarray, sigma_um: float,
                        src: int, dst: int) -> np.ndarray | None:
    """The shortest polyline from ``nodes[src]`` to ``nodes[dst]`` over the collision-free ``pairs`` of nodes
    (one batched exact check, then Dijkstra); None when they are not connected."""
    if len(pairs) == 0:
        return None
    ok = ws.segments_valid(nodes[pairs[:, 0]], nodes[pairs[:, 1]], sigma_um)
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


def triangle_inequality(ws: Workspace, points: np.ndarray, sigma_um: float, window: int = 48) -> np.ndarray:
    """TriangleInequality (eqs. 2-3): replace two sides xi_1-xi_2-xi_3 by the third side xi_1-xi_3 wherever it
    is collision-free. A greedy pass jumps from each node to the farthest visible node among the next
    ``window`` (one batched check per jump); the shortest path over every visible pair of the remaining
    nodes then gives the shortest path through a subsequence of them."""
    pts = np.asarray(points, float)
    if len(pts) <= 2:
        return pts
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
    out = shortest_over_nodes(ws, pts, np.column_stack([i, j]), sigma_um, 0, len(pts) - 1)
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


def biased_sampling(ws: Workspace, points: np.ndarray, sigma_um: float, radius_um: float, gap_um: float,
                    max_corners: int = 2) -> list[np.ndarray]:
    """BiasedSampling: nodes as close to the walls as the buffer allows, near each bend of the path.

    For every interior path node the nearest (up to ``max_corners``) convex wall corners within
    sigma_h + ``radius_um`` contribute points on their buffer arc (:func:`corner_arc`). Returns one layer of
    nodes per path node (the path node first, then its valid biased nodes).
    """
    pts = np.asarray(points, float)
    corners = ws.convex_corners
    layers = [pts[:1]]
    for v in pts[1:-1]:
        layer = [v[None, :]]
        if len(corners):
            d = np.linalg.norm(corners[:, :2] - v, axis=1)
            close = np.flatnonzero(d <= sigma_um + radius_um)
            for c in close[np.argsort(d[close])][:max_corners]:
                arc = corner_arc(corners[c], sigma_um, gap_um)
                layer.append(arc[ws.points_valid(arc, sigma_um)])
        layers.append(np.concatenate(layer))
    layers.append(pts[-1:])
    return layers


def triangle_inequality_layers(ws: Workspace, layers: list[np.ndarray], sigma_um: float,
                               window: int = 2) -> np.ndarray:
    """TriangleInequality over the biased nodes: the shortest path through the layers of
    :func:`biased_sampling`, where a node may connect to any node of its own layer and of the next
    ``window`` layers (the path's own sides are among these, so the result is never longer)."""
    nodes = np.concatenate(layers)
    bounds = np.cumsum([0] + [len(layer) for layer in layers])
    pairs = []
    for li in range(len(layers)):
        a = np.arange(bounds[li], bounds[li + 1])
        hi = bounds[min(li + window, len(layers) - 1) + 1]
        b = np.arange(bounds[li], hi)
        ia, ib = np.meshgrid(a, b, indexing="ij")
        keep = ib > ia
        pairs.append(np.column_stack([ia[keep], ib[keep]]))
    out = shortest_over_nodes(ws, nodes, np.concatenate(pairs), sigma_um, 0, len(nodes) - 1)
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


def orrt_star(ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, rng: np.random.Generator,
              *, K: int, r: float, step_um: float, goal_bias: float = 0.05, K_max: int | None = None,
              triangle: bool = True, biased: bool = True, smooth: bool = True, bias_radius_um: float = 0.0,
              bias_gap_um: float = 0.0, bias_window: int = 2, smooth_iterations: int = 2,
              smooth_max_cut_um: float = 20.0, hint: np.ndarray | None = None) -> ORRTResult:
    """Algorithm 1 from ``start`` to ``goal`` (both valid points) in the buffered space of ``sigma_um``.

    The tree grows for ``K`` iterations (and on up to ``K_max`` while no path is found); the post-processing
    then runs on the tree's path to the goal. See :class:`swarmbus_plugins.planners.plugins.ORRTStar` for
    the parameters.
    """
    import time

    start, goal = np.asarray(start, float), np.asarray(goal, float)
    K_max = max(K, K_max or K)
    if collision_check(ws, start, goal, sigma_um):  # the straight line is optimal: nothing to grow
        pts = np.stack([start, goal])
        length = path_length(pts)
        return ORRTResult(pts, True, 2, 0, {"rrt": length})
    tree = init_tree(start, K + 2)
    sampler = Sampler(ws, sigma_um, goal, rng, goal_bias, hint)
    k = 0
    while k < K or (tree.goal_index < 0 and k < K_max):
        k += 1
        x_rand = sampler(k)
        i_near = nearest(tree, x_rand)
        x_new = steer(x_rand, tree.nodes[i_near], step_um)
        if np.array_equal(x_new, tree.nodes[i_near]):
            continue
        x_new = collision_check_partial(ws, tree.nodes[i_near], x_new, sigma_um)
        if x_new is None:
            continue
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
    if tree.goal_index < 0:
        return ORRTResult(np.stack([start]), False, tree.n, k, {})
    t0 = time.perf_counter()
    pts = tree.path_to(tree.goal_index)
    stages = {"rrt": path_length(pts)}
    gap = bias_gap_um if bias_gap_um > 0 else max(0.01 * sigma_um, 0.5)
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
    return ORRTResult(pts, True, tree.n, k, stages, time.perf_counter() - t0)
