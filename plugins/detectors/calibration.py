"""Pixel-to-micrometre calibration of a camera frame, as an affine map from image to world coordinates.

The frame convention shared with the simulator: pixel (col, row) centre maps to
x = (col + 0.5) * um_per_px, y = H - (row + 0.5) * um_per_px with H = rows * um_per_px (row 0 is the top
edge, y up). A camera mounted mirrored is described by ``flip`` (applied to the image before that mapping)
and an arena whose corner is not at the world origin by ``origin_um`` (added after it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FLIPS = ("none", "x", "y", "xy")


@dataclass(frozen=True)
class Calibration:
    """Image-to-world map for frames of ``shape`` (rows, cols)."""

    um_per_px: float
    shape: tuple[int, int]
    origin_um: tuple[float, float] = (0.0, 0.0)
    flip: str = "none"

    def __post_init__(self) -> None:
        if self.flip not in FLIPS:
            raise ValueError(f"flip must be one of {FLIPS}, not {self.flip!r}")

    @property
    def _signs(self) -> tuple[float, float]:
        return (-1.0 if "x" in self.flip else 1.0, -1.0 if "y" in self.flip else 1.0)

    def to_um(self, col: np.ndarray | float, row: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) in micrometres of fractional pixel coordinates (pixel centres at integers)."""
        rows, cols = self.shape
        sx, sy = self._signs
        c = np.asarray(col, float) if sx > 0 else (cols - 1) - np.asarray(col, float)
        r = np.asarray(row, float) if sy > 0 else (rows - 1) - np.asarray(row, float)
        x = (c + 0.5) * self.um_per_px + self.origin_um[0]
        y = (rows - r - 0.5) * self.um_per_px + self.origin_um[1]
        return x, y

    def to_px(self, x_um: np.ndarray | float, y_um: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Fractional pixel (col, row) of world points; the inverse of :meth:`to_um`."""
        rows, cols = self.shape
        sx, sy = self._signs
        c = (np.asarray(x_um, float) - self.origin_um[0]) / self.um_per_px - 0.5
        r = rows - 0.5 - (np.asarray(y_um, float) - self.origin_um[1]) / self.um_per_px
        return (c if sx > 0 else (cols - 1) - c), (r if sy > 0 else (rows - 1) - r)

    def angle_to_world(self, angle_img: float) -> float:
        """World angle (rad, from +x towards +y) of a direction at ``angle_img`` in image axes (col, row)."""
        sx, sy = self._signs
        return math.atan2(-sy * math.sin(angle_img), sx * math.cos(angle_img))

    def angle_to_image(self, angle_um: float) -> float:
        """Image angle of a world direction; the inverse of :meth:`angle_to_world`."""
        sx, sy = self._signs
        return math.atan2(-sy * math.sin(angle_um), sx * math.cos(angle_um))
