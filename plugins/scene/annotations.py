"""What a person at the microscope wants drawn on the camera image, as ``foxglove.ImageAnnotations``.

The swarm as the outline of its ribbon with a heading arrow, every target as a circle with its id (orange
while active, grey once tracked), every candidate path (grey), the selected path (green, thicker) and the
collision buffer sigma_h around the walls (blue), all in the image's pixels through a :class:`CameraModel`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon, box
from shapely.ops import split

from swarmbus.contract.foxglove import (
    CircleAnnotation,
    Color,
    ImageAnnotations,
    Point2,
    PointsAnnotation,
    TextAnnotation,
)
from swarmbus.contract.messages import Candidates, SelectedPath, Swarm, Targets, Time

from .camera import CameraModel

LINE_LOOP, LINE_STRIP, LINE_LIST = 2, 3, 4
CLEAR = Color(0.0, 0.0, 0.0, 0.0)
SWARM = Color(0.15, 0.45, 1.0)
LOST = Color(0.6, 0.6, 0.6)
ACTIVE = Color(1.0, 0.55, 0.0)
TRACKED = Color(0.6, 0.6, 0.6)
SELECTED = Color(0.1, 0.8, 0.2)
CANDIDATE = Color(0.55, 0.55, 0.55, 0.9)
BUFFER = Color(0.2, 0.4, 1.0, 0.7)
BUFFER_FILL = Color(0.2, 0.4, 1.0, 0.12)
LABEL_BG = Color(0.0, 0.0, 0.0, 0.55)
WHITE = Color(1.0, 1.0, 1.0)


def _pts(model: CameraModel, xy_um: Any) -> list[Point2]:
    return [Point2(float(u), float(v)) for u, v in model.points(np.asarray(xy_um, float))]


def swarm_outline_um(swarm: Swarm, width_um: float) -> np.ndarray:
    """The four corners (um) of the swarm's ribbon: ``length_um`` along its heading, ``width_um`` across."""
    c, s = math.cos(swarm.heading_rad), math.sin(swarm.heading_rad)
    half_l, half_w = max(swarm.length_um, 1.0) / 2.0, width_um / 2.0
    along, across = np.array([c, s]) * half_l, np.array([-s, c]) * half_w
    centre = np.array([swarm.x_um, swarm.y_um])
    return np.array([centre + along + across, centre - along + across, centre - along - across,
                     centre + along - across])


def heading_arrow_um(swarm: Swarm) -> np.ndarray:
    """Line-list segments (um) of an arrow from the swarm's centre along its heading, head included."""
    length = max(swarm.length_um, 1.0) * 0.9
    c, s = math.cos(swarm.heading_rad), math.sin(swarm.heading_rad)
    tip = np.array([swarm.x_um + c * length, swarm.y_um + s * length])
    head = length * 0.3
    left = tip - head * np.array([math.cos(swarm.heading_rad - 0.45), math.sin(swarm.heading_rad - 0.45)])
    right = tip - head * np.array([math.cos(swarm.heading_rad + 0.45), math.sin(swarm.heading_rad + 0.45)])
    centre = np.array([swarm.x_um, swarm.y_um])
    return np.array([centre, tip, tip, left, tip, right])


def _grown_walls(walls: list[np.ndarray], sigma_h_um: float,
                 arena_um: tuple[float, float] | None = None) -> list[Polygon]:
    """The walls grown by sigma_h; with ``arena_um`` (W, H) also the band along the border, clipped to it."""
    if sigma_h_um <= 0 or (not walls and arena_um is None):
        return []
    parts = [Polygon(w).buffer(sigma_h_um, quad_segs=4) for w in walls if len(w) >= 3]
    if arena_um is not None:
        arena = box(0.0, 0.0, *arena_um)
        parts.append(arena.difference(arena.buffer(-sigma_h_um, join_style="mitre")))
    grown = shapely.union_all(parts)
    if arena_um is not None:
        grown = grown.intersection(box(0.0, 0.0, *arena_um))
    return [p for p in getattr(grown, "geoms", [grown]) if isinstance(p, Polygon) and not p.is_empty]


def buffer_rings_um(walls: list[np.ndarray], sigma_h_um: float,
                    arena_um: tuple[float, float] | None = None) -> list[np.ndarray]:
    """Outlines (um) of the walls grown by the collision buffer sigma_h (eq. 1), merged where they meet.

    With ``arena_um`` the arena's border counts as a wall too, as it does for the planners.

    Every boundary is one ring: the outer outline of each grown region and the outline of each hole in it.
    """
    rings = []
    for poly in _grown_walls(walls, sigma_h_um, arena_um):
        rings.append(np.asarray(poly.exterior.coords))
        rings += [np.asarray(hole.coords) for hole in poly.interiors]
    return rings


def buffer_pieces_um(walls: list[np.ndarray], sigma_h_um: float,
                     arena_um: tuple[float, float] | None = None) -> list[np.ndarray]:
    """The grown walls as hole-free pieces (um) that tile them, so a viewer can fill them as plain polygons.

    An image annotation fills a line loop without holes; a region that encloses a hole is cut by a vertical
    line through the hole until no piece has one.
    """
    todo, pieces = _grown_walls(walls, sigma_h_um, arena_um), []
    while todo:
        poly = todo.pop()
        if not poly.interiors:
            pieces.append(np.asarray(poly.exterior.coords))
            continue
        x = Polygon(poly.interiors[0]).representative_point().x
        _, y0, _, y1 = poly.bounds
        for part in getattr(split(poly, LineString([(x, y0 - 1), (x, y1 + 1)])), "geoms", []):
            if isinstance(part, Polygon) and not part.is_empty and part.area > 0:
                todo.append(part)
    return pieces


LABEL_PX = 14.0


def _label_position(model: CameraModel, u: float, v: float, r_px: float, label: str) -> Point2:
    """Top-right of a circle, or top-left where the label would run off the image's right edge."""
    rows, cols = model.shape
    width = 0.6 * LABEL_PX * len(label)  # about a glyph's advance in the viewers' sans-serif fonts
    x = u + 0.75 * r_px
    if x + width > cols:
        x = u - 0.75 * r_px - width
    y = max(v - 0.75 * r_px, LABEL_PX)
    return Point2(float(max(x, 0.0)), float(min(y, rows)))


def image_annotations(model: CameraModel, stamp: Time, swarm: Swarm | None, targets: Targets | None,
                      candidates: Candidates | None, path: SelectedPath | None,
                      buffer: tuple[list[np.ndarray], list[np.ndarray]], swarm_width_um: float) -> ImageAnnotations:
    """The annotations of one camera image; ``buffer`` is (hole-free pieces, rings) of the grown walls in um.

    Lengths (thickness, font size) are in pixels.
    """
    points: list[PointsAnnotation] = []
    circles: list[CircleAnnotation] = []
    texts: list[TextAnnotation] = []
    pieces, rings = buffer
    for piece in pieces:  # filled without an outline: the cuts between pieces stay invisible
        points.append(PointsAnnotation(timestamp=stamp, type=LINE_LOOP, points=_pts(model, piece),
                                       outline_color=CLEAR, fill_color=BUFFER_FILL, thickness=0.0))
    for ring in rings:
        points.append(PointsAnnotation(timestamp=stamp, type=LINE_LOOP, points=_pts(model, ring),
                                       outline_color=BUFFER, thickness=1.0))
    if candidates is not None:
        for p in candidates.paths:
            if p.success and len(p.points_um) >= 2:
                points.append(PointsAnnotation(timestamp=stamp, type=LINE_STRIP, points=_pts(model, p.points_um),
                                               outline_color=CANDIDATE, thickness=1.5))
    if path is not None and len(path.points_um) >= 2:
        points.append(PointsAnnotation(timestamp=stamp, type=LINE_STRIP, points=_pts(model, path.points_um),
                                       outline_color=SELECTED, thickness=3.0))
    if targets is not None:
        for t in targets.targets:
            (u, v), = model.points([[t.x_um, t.y_um]])
            colour = ACTIVE if t.active else TRACKED
            circles.append(CircleAnnotation(timestamp=stamp, position=Point2(float(u), float(v)),
                                            diameter=2.0 * t.radius_um / model.um_per_px, thickness=2.0,
                                            fill_color=CLEAR, outline_color=colour))
            label = f"{t.id}" + (" (next)" if path is not None and path.target_id == t.id else "")
            texts.append(TextAnnotation(timestamp=stamp, text=label, font_size=LABEL_PX, text_color=colour,
                                        background_color=LABEL_BG,
                                        position=_label_position(model, u, v, t.radius_um / model.um_per_px, label)))
    if swarm is not None:
        colour = LOST if swarm.lost else SWARM
        points.append(PointsAnnotation(timestamp=stamp, type=LINE_LOOP,
                                       points=_pts(model, swarm_outline_um(swarm, swarm_width_um)),
                                       outline_color=colour, thickness=2.0))
        points.append(PointsAnnotation(timestamp=stamp, type=LINE_LIST, points=_pts(model, heading_arrow_um(swarm)),
                                       outline_color=colour, thickness=2.0))
        if swarm.lost:
            (u, v), = model.points([[swarm.x_um, swarm.y_um]])
            texts.append(TextAnnotation(timestamp=stamp, position=Point2(float(u), float(v)), text="swarm lost",
                                        font_size=14.0, text_color=WHITE, background_color=LABEL_BG))
    return ImageAnnotations(stamp_ns=stamp.sec * 1_000_000_000 + stamp.nsec, circles=circles, points=points,
                            texts=texts)
