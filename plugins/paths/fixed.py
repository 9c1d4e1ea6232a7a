"""The ``fixed_path`` planner: a preset path (circle, square or explicit points) published at a low rate."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.geometry import polyline_length
from swarmbus.contract.messages import SelectedPath
from swarmbus.contract.plugin import Plugin, param


def circle(centre_um: tuple[float, float], radius_um: float, n_points: int, start_rad: float = 0.0,
           clockwise: bool = False) -> np.ndarray:
    """A closed polygon of ``n_points`` segments on the circle, starting at angle ``start_rad``."""
    sign = -1.0 if clockwise else 1.0
    a = start_rad + sign * np.linspace(0.0, 2 * math.pi, n_points + 1)
    return np.stack([centre_um[0] + radius_um * np.cos(a), centre_um[1] + radius_um * np.sin(a)], axis=1)


def square(centre_um: tuple[float, float], side_um: float, clockwise: bool = False) -> np.ndarray:
    """A closed square of side ``side_um`` around the centre, from its bottom-left corner."""
    h = side_um / 2
    corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h], [-h, -h]])
    if clockwise:
        corners = corners[::-1]
    return corners + np.asarray(centre_um, dtype=float)


def repeat(points: np.ndarray, laps: int) -> np.ndarray:
    """A closed path followed ``laps`` times (the joints are not duplicated)."""
    if laps <= 1:
        return points
    return np.concatenate([points] + [points[1:]] * (laps - 1))


@dataclass
class Params:
    shape: str = param("circle", "circle, square, or points (then points_um)", choices=("circle", "square", "points"))
    centre_um: list[float] = param([], "centre [x, y] of the circle or square (um); empty: the world's centre")
    radius_um: float = param(500.0, "circle radius (um)", ge=0.0)
    n_points: int = param(72, "circle: number of segments per lap", ge=3)
    side_um: float = param(800.0, "square: side length (um)", ge=0.0)
    start_deg: float = param(-90.0, "circle: angle of the first point from the centre (deg)")
    clockwise: bool = param(False, "follow the shape clockwise")
    points_um: list[list[float]] = param([], "shape = points: the key points [[x, y], ...] (um)")
    laps: int = param(1, "follow a closed shape this many times (points are concatenated)", ge=1)
    target_id: int = param(0, "target id published with the path (a real target's id is not needed)", ge=0)


class FixedPath(Plugin):
    """Publishes one preset path on ``path`` at a low rate, for path-following studies without a planner.

    The path is a circle (``n_points`` segments of radius ``radius_um``, from ``start_deg``), a square of side
    ``side_um``, or the given ``points_um``; closed shapes can be repeated ``laps`` times. The same points are
    published at every tick, so a controller keeps its segment; the stamp is the clock's time.
    """

    name: ClassVar[str] = "fixed_path"
    kind: ClassVar[str] = "planner"
    Params: ClassVar[type] = Params
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[str, ...]] = ("path",)
    default_rate_hz: ClassVar[float] = 1.0
    reactive: ClassVar[bool] = False

    @classmethod
    def check_config(cls, params: Any, world: Any) -> list[str]:
        """The path is built as start() builds it, so its errors come before the run."""
        build_points(params, world)
        return []

    def start(self) -> None:
        self.points = build_points(self.params, self.node.world)
        self.length_um = polyline_length(self.points)

    def on_tick(self, now_ns: int) -> None:
        pts = [(float(x), float(y)) for x, y in self.points]
        self.node.publish("path", SelectedPath(stamp_ns=now_ns, target_id=self.params.target_id, points_um=pts,
                                       length_um=self.length_um))


def build_points(p: Any, world: Any = None) -> np.ndarray:
    """The path a ``fixed_path`` params table describes, in um."""
    if p.shape == "points":
        pts = np.asarray(p.points_um, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise SwarmbusError("fixed_path.params.points_um must hold at least two [x, y] points (um) when "
                                "shape = \"points\".")
        closed = bool(np.allclose(pts[0], pts[-1]))
        return repeat(pts, p.laps) if closed else pts
    if p.centre_um:
        if len(p.centre_um) != 2:
            raise SwarmbusError("fixed_path.params.centre_um must be [x, y] in um (or empty for the world's centre).")
        centre = (float(p.centre_um[0]), float(p.centre_um[1]))
    elif world is not None:
        centre = (world.width_um / 2, world.height_um / 2)
    else:
        raise SwarmbusError("fixed_path.params.centre_um is empty and the profile has no [world]; give the "
                            "centre [x, y] in um.")
    if p.shape == "circle":
        pts = circle(centre, p.radius_um, p.n_points, math.radians(p.start_deg), p.clockwise)
    else:
        pts = square(centre, p.side_um, p.clockwise)
    return repeat(pts, p.laps)
