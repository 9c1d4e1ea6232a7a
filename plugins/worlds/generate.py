"""Seeded world generators: mazes, rooms, combs, spirals and polygon fields, as pure functions.

Each generator draws one :class:`swarmbus.config.world.World` from a seed and an arena size in micrometres;
the same arguments give the same walls. Every corridor, door and gap is at least ``passage_um`` wide (450 um
by default: a swarm of 200 um with c_h = 1.75 needs 2 * 175 um), so every generated world is connected for
such a swarm, and each world offers more than one way around its walls (loops, several doors, a comb
with a diagonal wall), so a planner must pick the right homotopy class, not merely find a path. They are
the benchmark material planners were not tuned on (``swarmbus world generate``, ``swarmbus bench planners
--worlds corpus``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import shapely

from swarmbus.config.world import World

#: Wall thickness of generated walls in um.
WALL_UM = 40.0
#: The narrowest corridor, door or gap of a generated world in um.
PASSAGE_UM = 450.0


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """An axis-aligned rectangle as a counter-clockwise polygon."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _world(kind: str, seed: int, size_um: tuple[float, float], walls: list[np.ndarray],
           start_um: tuple[float, float]) -> World:
    name = f"gen-{kind}-{seed}"
    return World(name=name, size_um=(float(size_um[0]), float(size_um[1])), walls=tuple(walls),
                 start_um=(float(start_um[0]), float(start_um[1])), source=f"generated: {kind} seed {seed}")


def maze(seed: int, size_um: tuple[float, float], passage_um: float = PASSAGE_UM) -> World:
    """A grid maze: a random spanning tree of the cells (depth-first), then a few extra openings so that
    there are loops (several routes between most pairs of cells)."""
    rng = np.random.default_rng([seed, 1])
    w, h = size_um
    cell = passage_um + WALL_UM + 60.0
    nx, ny = max(2, int(w // cell)), max(2, int(h // cell))
    cw, chh = w / nx, h / ny
    # walls[i][j]: east wall of cell (i, j) and north wall of cell (i, j)
    east = np.ones((nx, ny), bool)
    north = np.ones((nx, ny), bool)
    seen = np.zeros((nx, ny), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        i, j = stack[-1]
        nbrs = [(a, b) for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))
                if 0 <= a < nx and 0 <= b < ny and not seen[a, b]]
        if not nbrs:
            stack.pop()
            continue
        a, b = nbrs[int(rng.integers(len(nbrs)))]
        if a != i:
            east[min(a, i), j] = False
        else:
            north[i, min(b, j)] = False
        seen[a, b] = True
        stack.append((a, b))
    extra = max(2, (nx * ny) // 5)
    for _ in range(extra):  # loops
        i, j = int(rng.integers(nx)), int(rng.integers(ny))
        if rng.random() < 0.5 and i < nx - 1:
            east[i, j] = False
        elif j < ny - 1:
            north[i, j] = False
    t = WALL_UM / 2
    walls = []
    for i in range(nx):
        for j in range(ny):
            x1, y1 = (i + 1) * cw, (j + 1) * chh
            if i < nx - 1 and east[i, j]:
                walls.append(rect(x1 - t, j * chh - t if j else 0.0, x1 + t, min(y1 + t, h)))
            if j < ny - 1 and north[i, j]:
                walls.append(rect(i * cw - t if i else 0.0, y1 - t, min(x1 + t, w), y1 + t))
    return _world("maze", seed, size_um, walls, (cw / 2, chh / 2))


def rooms(seed: int, size_um: tuple[float, float], passage_um: float = PASSAGE_UM) -> World:
    """Rooms on a 2 x 2 to 3 x 3 grid, every inner wall with one or two doors at random places, so a route
    chooses between doors."""
    rng = np.random.default_rng([seed, 2])
    w, h = size_um
    nx, ny = int(rng.integers(2, 4)), int(rng.integers(2, 4))
    t = WALL_UM / 2
    walls: list[np.ndarray] = []

    def wall_with_doors(length: float, make: Callable[[float, float], np.ndarray]) -> None:
        doors = int(rng.integers(1, 3))
        free: list[tuple[float, float]] = []
        for _ in range(doors * 20):
            if len(free) == doors:
                break
            a = float(rng.uniform(passage_um * 0.2, length - passage_um * 1.2))
            if all(abs(a - b) > 1.5 * passage_um for b, _ in free):
                free.append((a, a + passage_um))
        free.sort()
        pos = 0.0
        for a, b in free:
            if a - pos > 1.0:
                walls.append(make(pos, a))
            pos = b
        if length - pos > 1.0:
            walls.append(make(pos, length))

    for i in range(1, nx):
        x = i * w / nx
        for j in range(ny):
            y0, y1 = j * h / ny, (j + 1) * h / ny
            wall_with_doors(y1 - y0, lambda a, b, x=x, y0=y0: rect(x - t, y0 + a, x + t, y0 + b))
    for j in range(1, ny):
        y = j * h / ny
        for i in range(nx):
            x0, x1 = i * w / nx, (i + 1) * w / nx
            wall_with_doors(x1 - x0, lambda a, b, y=y, x0=x0: rect(x0 + a, y - t, x0 + b, y + t))
    return _world("rooms", seed, size_um, walls, (w / nx / 2, h / ny / 2))


def comb(seed: int, size_um: tuple[float, float], passage_um: float = PASSAGE_UM) -> World:
    """A comb: teeth from the bottom and the top edge of random lengths (alternating, so the route weaves), and
    a free-standing diagonal polygon wall in one of the bays that a route passes on either side."""
    rng = np.random.default_rng([seed, 3])
    w, h = size_um
    t = WALL_UM / 2
    wide = 2.6 * passage_um  # the bay with the diagonal wall
    narrow = 1.3 * passage_um
    n = max(1, int((w - wide) // narrow))  # teeth; n + 1 bays
    k = int(rng.integers(n + 1))
    widths = np.full(n + 1, (w - wide) / n)
    widths[k] = wide
    xs = np.cumsum(widths)[:-1] + rng.uniform(-20, 20, n)
    walls = []
    for i, x in enumerate(xs):
        length = min(float(rng.uniform(0.5, 0.8)) * h, h - passage_um - 10.0)
        if i % 2 == 0:
            walls.append(rect(x - t, 0.0, x + t, length))
        else:
            walls.append(rect(x - t, h - length, x + t, h))
    left = xs[k - 1] if k > 0 else 0.0
    right = xs[k] if k < n else w
    cx, cy = (left + right) / 2, float(rng.uniform(0.4, 0.6)) * h
    room = (right - left) / 2 - passage_um - WALL_UM  # half the horizontal extent the wall may take
    phi = float(rng.uniform(0.25, 0.5)) * float(rng.choice([1, -1]))  # from the vertical
    half = min(0.2 * h, room / max(abs(math.sin(phi)), 1e-3))
    u = np.array([math.sin(phi), math.cos(phi)])
    nrm = np.array([-u[1], u[0]]) * t
    a, b = np.array([cx, cy]) - half * u, np.array([cx, cy]) + half * u
    walls.append(np.array([a - nrm, b - nrm, b + nrm, a + nrm], float))
    return _world("comb", seed, size_um, walls, ((xs[0] if n else w) / 2, h / 2))


def spiral(seed: int, size_um: tuple[float, float], passage_um: float = PASSAGE_UM) -> World:
    """A square spiral wall winding inwards from one corner (the corridor along the border leads round it),
    with a shortcut gap cut into one of its arms, so there are two ways to the centre."""
    rng = np.random.default_rng([seed, 4])
    w, h = size_um
    t = WALL_UM / 2
    pitch = passage_um + WALL_UM + float(rng.uniform(0.0, 60.0))
    pos = np.array([pitch, pitch])
    dirs = [np.array(d, float) for d in ((1, 0), (0, 1), (-1, 0), (0, -1))]
    lengths = [w - 2 * pitch, h - 2 * pitch]
    k = 0
    segs: list[tuple[np.ndarray, np.ndarray]] = []
    while True:
        base = w if k % 2 == 0 else h
        length = base - (2 + max(0, (k - 1) // 2)) * pitch if k >= 2 else lengths[k]
        if length < pitch:
            break
        end = pos + dirs[k % 4] * length
        segs.append((pos, end))
        pos, k = end, k + 1
    cut = int(rng.integers(1, len(segs))) if len(segs) > 2 else -1
    walls = []
    for i, (a, b) in enumerate(segs):
        lo, hi = np.minimum(a, b) - t, np.maximum(a, b) + t
        span = float(np.max(hi - lo))
        if i == cut and span > 3 * passage_um:  # the shortcut through this arm
            axis = int(np.argmax(hi - lo))
            mid = float(rng.uniform(lo[axis] + passage_um, hi[axis] - 2 * passage_um))
            first_hi, second_lo = hi.copy(), lo.copy()
            first_hi[axis], second_lo[axis] = mid, mid + passage_um
            walls.append(rect(*lo, *first_hi))
            walls.append(rect(*second_lo, *hi))
            continue
        walls.append(rect(*lo, *hi))
    if rng.random() < 0.5:  # mirror left-right, so the spiral turns either way
        walls = [np.column_stack([w - p[:, 0], p[:, 1]])[::-1] for p in walls]
        return _world("spiral", seed, size_um, walls, (w - pitch / 2, pitch / 2))
    return _world("spiral", seed, size_um, walls, (pitch / 2, pitch / 2))


def polygons(seed: int, size_um: tuple[float, float], passage_um: float = PASSAGE_UM) -> World:
    """A field of random convex polygons (triangles to hexagons, some long and thin, at any angle), each at
    least ``passage_um`` from every other and from the border, so the free space is connected."""
    rng = np.random.default_rng([seed, 5])
    w, h = size_um
    count = int(rng.integers(6, 11)) * int(max(1, round(w * h / 2500.0**2)))
    placed: list[shapely.Polygon] = []
    border = shapely.box(0, 0, w, h).exterior
    start = (passage_um / 2 + 10.0, passage_um / 2 + 10.0)
    for _ in range(count * 40):
        if len(placed) >= count:
            break
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        n = int(rng.integers(3, 7))
        radius = float(rng.uniform(80.0, 300.0))
        stretch = float(rng.uniform(1.0, 3.0))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        pts = np.column_stack([stretch * radius * np.cos(ang), radius * np.sin(ang)])
        rot = float(rng.uniform(0, np.pi))
        c, s = math.cos(rot), math.sin(rot)
        pts = pts @ np.array([[c, -s], [s, c]]).T + (cx, cy)
        poly = shapely.Polygon(pts).convex_hull
        if poly.area < 2e4 or poly.distance(border) < passage_um or poly.distance(shapely.Point(start)) < passage_um:
            continue
        if any(poly.distance(q) < passage_um for q in placed):
            continue
        placed.append(poly)
    walls = [np.asarray(shapely.geometry.polygon.orient(p).exterior.coords[:-1], float) for p in placed]
    return _world("polygons", seed, size_um, walls, start)


#: Generator functions by kind, as ``swarmbus world generate --kind`` names them.
GENERATORS: dict[str, Callable[..., World]] = {"maze": maze, "rooms": rooms, "comb": comb, "spiral": spiral,
                                               "polygons": polygons}

#: The fixed-seed benchmark corpus: every kind at these seeds, 2500 x 2500 um.
CORPUS_SEEDS = (1, 2, 3)
CORPUS_SIZE_UM = (2500.0, 2500.0)


def connected(world: World, radius_um: float = PASSAGE_UM * 0.39) -> bool:
    """Whether a disc of ``radius_um`` (175 um: a 200 um swarm with c_h = 1.75) can reach every part of the
    world's free space from every other: the free space shrunk by the radius is one piece."""
    free = shapely.box(0, 0, *world.size_um)
    if world.walls:
        free = free.difference(shapely.union_all([shapely.Polygon(p) for p in world.walls]))
    core = free.buffer(-radius_um)
    return not core.is_empty and len(getattr(core, "geoms", [core])) == 1 and \
        bool(core.contains(shapely.Point(world.start_um)))


def generate(kind: str, seed: int, size_um: tuple[float, float] = CORPUS_SIZE_UM) -> World:
    """The world of ``kind`` drawn with ``seed`` in an arena of ``size_um``; a draw that is not
    :func:`connected` (rare: a diagonal wall that closes a bay) is redrawn from a derived seed."""
    size = (float(size_um[0]), float(size_um[1]))
    if min(size) < 3 * PASSAGE_UM:
        raise ValueError(f"a generated world needs at least {3 * PASSAGE_UM:g} um on each side, not {size}")
    fn = GENERATORS[kind]
    for attempt in range(64):
        world = fn(int(seed) if attempt == 0 else int(seed) * 1000 + attempt, size)
        if connected(world):
            name = f"gen-{kind}-{seed}"
            return World(name, world.size_um, world.walls, world.start_um, source=f"generated: {kind} seed {seed}")
    raise ValueError(f"no connected {kind} world for seed {seed} in {size}")


def corpus() -> list[World]:
    """The fixed-seed benchmark corpus: every kind at :data:`CORPUS_SEEDS`, in a fixed order."""
    return [generate(kind, seed) for kind in GENERATORS for seed in CORPUS_SEEDS]
