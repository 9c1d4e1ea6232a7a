"""The world: the arena and its walls (the micromaze) in micrometres, and a raster view of it.

Coordinates are micrometres with the origin at the bottom-left corner and y pointing up. Walls are simple
polygons; the arena border counts as a wall. A world comes from a TOML file (rectangles and polygons), from
a binary image with a micrometre-per-pixel scale, or by name from the worlds that plugins register.
"""

from __future__ import annotations

import functools
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import shapely
from shapely.geometry.polygon import orient

from swarmbus.contract.errors import SwarmbusError


@dataclass(frozen=True)
class Raster:
    """Occupancy grid and clearance field of a world; row 0 is the top edge (y = height), as in an image."""

    um_per_px: float
    height_um: float
    #: 1 where a wall (or outside the arena) covers the pixel centre, else 0.
    occupancy: np.ndarray
    #: Distance in micrometres from each pixel centre to the nearest wall pixel or the arena border.
    clearance_um: np.ndarray

    def to_px(self, xy_um: np.ndarray) -> np.ndarray:
        """Fractional (col, row) pixel coordinates of points given in micrometres."""
        xy = np.asarray(xy_um, dtype=float)
        return np.stack([xy[..., 0] / self.um_per_px - 0.5, (self.height_um - xy[..., 1]) / self.um_per_px - 0.5],
                        axis=-1)

    def clearance_at(self, xy_um: np.ndarray) -> np.ndarray:
        """Clearance in micrometres at each point (nearest pixel); 0 outside the arena."""
        px = np.rint(self.to_px(xy_um)).astype(int)
        rows, cols = self.clearance_um.shape
        inside = (px[..., 0] >= 0) & (px[..., 0] < cols) & (px[..., 1] >= 0) & (px[..., 1] < rows)
        out = np.zeros(px.shape[:-1])
        out[inside] = self.clearance_um[px[..., 1][inside], px[..., 0][inside]]
        return out


@dataclass(frozen=True)
class World:
    """An arena of ``size_um`` with wall polygons, each an (N, 2) array of vertices in micrometres."""

    name: str
    size_um: tuple[float, float]
    walls: tuple[np.ndarray, ...] = ()
    #: A suggested start of the swarm, if the maze has a natural entrance.
    start_um: tuple[float, float] | None = None
    #: Suggested target starts; simulators draw seeded random starts where this is empty.
    targets_um: tuple[tuple[float, float], ...] = ()
    source: str = ""
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def width_um(self) -> float:
        return self.size_um[0]

    @property
    def height_um(self) -> float:
        return self.size_um[1]

    def to_dict(self) -> dict[str, Any]:
        """The world in the TOML layout (walls as polygons); ``world_from_dict`` reads it back unchanged."""
        out: dict[str, Any] = {"name": self.name, "size_um": list(self.size_um),
                               "walls": [{"polygon": w.tolist()} for w in self.walls]}
        if self.start_um is not None:
            out["start_um"] = list(self.start_um)
        if self.targets_um:
            out["targets_um"] = [list(t) for t in self.targets_um]
        return out

    def raster(self, um_per_px: float = 5.0) -> Raster:
        """The occupancy grid and clearance field at ``um_per_px``, computed once per scale."""
        if um_per_px not in self._cache:
            self._cache[um_per_px] = _rasterize(self, um_per_px)
        return self._cache[um_per_px]

    def geometry(self) -> shapely.MultiPolygon:
        """The walls as one shapely geometry (without the arena border), for exact distance queries."""
        if "geometry" not in self._cache:
            geom = shapely.MultiPolygon([shapely.Polygon(w) for w in self.walls])
            shapely.prepare(geom)
            self._cache["geometry"] = geom
        return self._cache["geometry"]

    def distance_to_walls_um(self, xy_um: np.ndarray) -> np.ndarray:
        """Exact distance from each point to the nearest wall or the arena border; 0 inside a wall or outside."""
        xy = np.asarray(xy_um, dtype=float)
        x, y = xy[..., 0], xy[..., 1]
        border = np.minimum(np.minimum(x, self.width_um - x), np.minimum(y, self.height_um - y))
        if not self.walls:
            return np.maximum(border, 0.0)
        d = shapely.distance(self.geometry(), shapely.points(x, y))
        return np.maximum(np.minimum(border, d), 0.0)

    def polygons_px(self, um_per_px: float) -> list[np.ndarray]:
        """Wall polygons in image pixel coordinates (x right, y down) for drawing with OpenCV."""
        return [np.stack([w[:, 0] / um_per_px, (self.height_um - w[:, 1]) / um_per_px], axis=1) for w in self.walls]


def _rasterize(world: World, um_per_px: float) -> Raster:
    """Occupancy by the pixel-centre rule: a pixel is wall when its centre lies in a wall polygon (edges included)."""
    cols = int(round(world.width_um / um_per_px))
    rows = int(round(world.height_um / um_per_px))
    occ = np.zeros((rows, cols), np.uint8)
    for poly in world.walls:
        _fill_polygon(occ, poly, um_per_px, world.height_um)
    padded = np.pad(1 - occ, 1, constant_values=0)  # the border is a wall
    dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    # distanceTransform measures to the nearest wall pixel centre; half a pixel reaches its edge.
    clearance = np.where(occ == 1, 0.0, np.maximum(dist - 0.5, 0.0)) * um_per_px
    return Raster(um_per_px, world.height_um, occ, clearance.astype(np.float32))


_EPS = 1e-9


def _fill_polygon(occ: np.ndarray, poly: np.ndarray, s: float, height_um: float) -> None:
    """Set every pixel of ``occ`` whose centre lies in the closed polygon ``poly`` (micrometres)."""
    rows, cols = occ.shape
    (x0, y0), (x1, y1) = poly.min(axis=0), poly.max(axis=0)
    c0 = max(math.ceil(x0 / s - 0.5 - _EPS), 0)
    c1 = min(math.floor(x1 / s - 0.5 + _EPS), cols - 1)
    r0 = max(math.ceil((height_um - y1) / s - 0.5 - _EPS), 0)
    r1 = min(math.floor((height_um - y0) / s - 0.5 + _EPS), rows - 1)
    if c0 > c1 or r0 > r1:
        return
    if _is_axis_rect(poly):
        occ[r0:r1 + 1, c0:c1 + 1] = 1
        return
    xs = (np.arange(c0, c1 + 1) + 0.5) * s
    ys = height_um - (np.arange(r0, r1 + 1) + 0.5) * s
    shape = shapely.Polygon(poly)
    shapely.prepare(shape)
    inside = shapely.intersects_xy(shape, xs[None, :], ys[:, None])
    occ[r0:r1 + 1, c0:c1 + 1] |= inside.astype(np.uint8)


def _is_axis_rect(poly: np.ndarray) -> bool:
    if len(poly) == 5 and np.array_equal(poly[0], poly[-1]):
        poly = poly[:4]
    if len(poly) != 4:
        return False
    nxt = np.roll(poly, -1, axis=0)
    horizontal = poly[:, 1] == nxt[:, 1]
    vertical = poly[:, 0] == nxt[:, 0]
    return bool(np.all(horizontal ^ vertical) and horizontal[0] != horizontal[1])


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """The polygon of an axis-aligned rectangle, counter-clockwise."""
    xa, xb = sorted((x0, x1))
    ya, yb = sorted((y0, y1))
    return np.array([[xa, ya], [xb, ya], [xb, yb], [xa, yb]], float)


#: The keys of a world table (a world TOML file, or what World.to_dict writes).
WORLD_KEYS = {"name", "description", "size_um", "walls", "start_um", "targets_um"}


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def world_from_dict(data: dict[str, Any], name: str, source: str = "") -> World:
    """Build a world from the TOML layout: ``size_um = [W, H]`` and ``[[walls]]`` with ``rect`` or ``polygon``.

    Every number must be finite; walls lie inside the arena (0..W x 0..H, the border included), rectangles
    have a positive width and height, and the suggested start lies in the arena outside every wall.
    """
    where = source or name

    def fail(key: str, what: str) -> SwarmbusError:
        return SwarmbusError(f"{where}: key '{key}' {what}")

    unknown = sorted(set(data) - WORLD_KEYS)
    if unknown:
        raise fail(unknown[0], f"is not a world key; allowed: {', '.join(sorted(WORLD_KEYS))} (a key written after "
                               f"a [[walls]] table belongs to that wall: put world keys above the first one).")
    size = data.get("size_um")
    if not (isinstance(size, list) and len(size) == 2 and all(_finite(v) and v > 0 for v in size)):
        raise fail("size_um", f"is {size!r}; it must be [width, height] in micrometres, both positive and finite.")
    width, height = float(size[0]), float(size[1])
    inside = f"inside the arena, 0..{width:g} x 0..{height:g} um (the border is a wall already)"
    walls = []
    if not isinstance(data.get("walls", []), list):
        raise fail("walls", "must be a list of [[walls]] tables, each with rect = [...] or polygon = [...].")
    for i, wall in enumerate(data.get("walls", [])):
        key = f"walls[{i}]"
        if not isinstance(wall, dict) or len({"rect", "polygon"} & set(wall)) != 1 or len(wall) != 1:
            extra = sorted(set(wall) - {"rect", "polygon"}) if isinstance(wall, dict) else []
            also = f" It also holds {', '.join(extra)}; a key written after [[walls]] belongs to that wall." \
                if extra else ""
            raise fail(key, f"must hold exactly one of rect = [x0, y0, x1, y1] or polygon = [[x, y], ...].{also}")
        if "rect" in wall:
            r = wall["rect"]
            if not (isinstance(r, list) and len(r) == 4 and all(_finite(v) for v in r)):
                raise fail(f"{key}.rect", f"is {r!r}; it must be [x0, y0, x1, y1] in micrometres, finite numbers.")
            if r[0] == r[2] or r[1] == r[3]:
                raise fail(f"{key}.rect", f"is {r!r}, a rectangle of zero width or height; x0 != x1 and y0 != y1.")
            poly = rect(*map(float, r))
        else:
            try:
                poly = np.array(wall["polygon"], float)
            except (TypeError, ValueError):
                poly = np.zeros((0,))
            if poly.ndim != 2 or poly.shape[1] != 2 or len(poly) < 3:
                raise fail(f"{key}.polygon", "must be a list of at least three [x, y] vertices in micrometres.")
            if not np.isfinite(poly).all() or not all(_finite(v) for xy in wall["polygon"] for v in xy):
                raise fail(f"{key}.polygon", "has a vertex that is not a finite number; give [x, y] in micrometres.")
            if not shapely.Polygon(poly).is_valid or shapely.Polygon(poly).area <= 0:
                raise fail(f"{key}.polygon", "must be a simple polygon with positive area (its edges may not cross).")
        if poly[:, 0].min() < 0 or poly[:, 1].min() < 0 or poly[:, 0].max() > width or poly[:, 1].max() > height:
            what = "rect" if "rect" in wall else "polygon"
            raise fail(f"{key}.{what}", f"reaches outside the world: every wall must lie {inside}.")
        walls.append(poly)
    start = data.get("start_um")
    if start is not None and not (isinstance(start, list) and len(start) == 2 and all(_finite(v) for v in start)):
        raise fail("start_um", f"is {start!r}; it must be [x, y] in micrometres, finite numbers.")
    targets = data.get("targets_um", [])
    if not isinstance(targets, list):
        raise fail("targets_um", "must be a list of [x, y] points in micrometres.")
    for i, t in enumerate(targets):
        if not (isinstance(t, list) and len(t) == 2 and all(_finite(v) for v in t)):
            raise fail(f"targets_um[{i}]", f"is {t!r}; it must be [x, y] in micrometres, finite numbers.")
        if not (0 <= t[0] <= width and 0 <= t[1] <= height):
            raise fail(f"targets_um[{i}]", f"is {t!r}, outside the world; a target must lie {inside}.")
    world = World(name=str(data.get("name", name)), size_um=(width, height), walls=tuple(walls),
                  start_um=tuple(map(float, start)) if start else None,
                  targets_um=tuple(tuple(map(float, t)) for t in targets), source=source)
    if world.start_um is not None:
        problem = start_problem(world, world.start_um)
        if problem:
            raise fail("start_um", problem)
    return world


def start_problem(world: World, xy_um: tuple[float, float]) -> str:
    """Why ``xy_um`` cannot be a start of the swarm (outside the arena or inside a wall), or "" when it can.

    A start in a wall is refused rather than moved, so a study never runs from a place its profile does not say.
    """
    x, y = xy_um
    if not (0 <= x <= world.width_um and 0 <= y <= world.height_um):
        return (f"is [{x:g}, {y:g}], outside the world; a start must lie inside 0..{world.width_um:g} x "
                f"0..{world.height_um:g} um.")
    for i, wall in enumerate(world.walls):
        if shapely.Polygon(wall).covers(shapely.Point(x, y)):
            return (f"is [{x:g}, {y:g}], inside wall {i} of world {world.name!r}; a start must lie in free space "
                    f"(`swarmbus world show {world.source or world.name}` draws the maze).")
    return ""


def load_world_toml(path: str | Path) -> World:
    """Load a world from a TOML file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SwarmbusError(f"{path}: world file not found.") from None
    except IsADirectoryError:
        raise SwarmbusError(f"{path}: is a directory, not a world file (TOML).") from None
    except UnicodeDecodeError:
        raise SwarmbusError(f"{path}: not a text file; a world file is TOML (an image world is given with "
                            f"image = \"maze.png\" and um_per_px).") from None
    except tomllib.TOMLDecodeError as exc:
        raise SwarmbusError(f"{path}: not valid TOML: {exc}.") from None
    return world_from_dict(data, path.stem, str(path))


def load_world_image(path: str | Path, um_per_px: float, walls: str = "dark", threshold: int = 128) -> World:
    """Load a world from a binary image of the maze; ``walls`` says whether walls are the dark or light pixels.

    Each wall pixel becomes exactly the square it covers, so the world's raster at ``um_per_px`` reproduces
    the image's wall pixels one for one (and a TOML maze drawn at that scale loads to the same raster). A
    connected wall region without enclosed free space becomes one rectilinear polygon; a region that encloses
    free space (say a frame around the maze) becomes the rectangles it decomposes into, since walls are
    simple polygons without holes.
    """
    path = Path(path)
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise SwarmbusError(f"{path}: not a readable image (PNG, JPEG, BMP or TIFF expected).")
    if walls not in ("dark", "light"):
        raise SwarmbusError(f"{path}: walls must be 'dark' or 'light', not {walls!r}.")
    if not (um_per_px > 0 and math.isfinite(um_per_px)):
        raise SwarmbusError(f"{path}: um_per_px must be a positive finite number, not {um_per_px!r}.")
    mask = ((img < threshold) if walls == "dark" else (img >= threshold)).astype(np.uint8)
    rows, cols = mask.shape
    return World(name=path.stem, size_um=(cols * um_per_px, rows * um_per_px),
                 walls=tuple(mask_to_polygons(mask, um_per_px)), source=str(path))


def mask_to_polygons(mask: np.ndarray, um_per_px: float) -> list[np.ndarray]:
    """Wall polygons in micrometres covering exactly the nonzero pixels of ``mask`` (row 0 at the top)."""
    rows = mask.shape[0]
    height = rows * um_per_px
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=4)
    polys: list[np.ndarray] = []
    for k in range(1, count):
        x, y, w, h = (int(v) for v in stats[k, :4])
        rects = [(c0 + x, r0 + y, c1 + x, r1 + y) for c0, r0, c1, r1 in _mask_rects(labels[y:y + h, x:x + w] == k)]
        boxes = [rect(c0 * um_per_px, height - r1 * um_per_px, c1 * um_per_px, height - r0 * um_per_px)
                 for c0, r0, c1, r1 in rects]
        if len(boxes) == 1:
            polys.append(boxes[0])
            continue
        merged = shapely.union_all([shapely.Polygon(b) for b in boxes])
        if isinstance(merged, shapely.Polygon) and not merged.interiors:
            outline = orient(shapely.simplify(merged, 0.0), 1.0)
            polys.append(np.asarray(outline.exterior.coords)[:-1].copy())
        else:
            polys.extend(boxes)
    return polys


def _mask_rects(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Cover a boolean mask with rectangles (c0, r0, c1, r1), ends exclusive, merging equal runs of rows."""
    open_runs: dict[tuple[int, int], int] = {}
    rects = []
    for r, row in enumerate(mask):
        edges = np.diff(np.concatenate(([0], row.astype(np.int8), [0])))
        runs = set(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))
        for run in [run for run in open_runs if run not in runs]:
            rects.append((run[0], open_runs.pop(run), run[1], r))
        for run in runs:
            open_runs.setdefault(run, r)
    rects.extend((run[0], r0, run[1], len(mask)) for run, r0 in open_runs.items())
    return sorted(rects, key=lambda t: (t[1], t[0]))


@functools.cache
def builtin_world(path: str) -> World:
    """Load a TOML world shipped inside a package, once per process."""
    return load_world_toml(path)
