"""The camera model that lays the maze over the camera image: pure functions, shared by the scene tool and tests.

The frame convention is the simulator's and the blob detector's: pixel (col, row) centre at
x = origin_x + (col + 0.5) * um_per_px, y = origin_y + H - (row + 0.5) * um_per_px, H = rows * um_per_px (row 0
at the top, y up). A microscope images the plane of the maze; a pinhole camera looking straight down from
``height_mm`` with focal length ``height_mm * 1000 / um_per_px`` pixels maps that plane exactly so. Foxglove
draws the 3D scene from such a camera's CameraCalibration and the FrameTransform from the maze frame to the
camera frame (optical convention: x right, y down, z into the scene), so maze, paths and swarm lie on the
image. ImageAnnotations use pixel coordinates from the top-left corner of the top-left pixel, which is the
pixel-centre coordinate plus one half.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """Where a camera of ``shape`` (rows, cols) at ``um_per_px`` sees the maze plane."""

    um_per_px: float
    shape: tuple[int, int]
    origin_um: tuple[float, float] = (0.0, 0.0)
    #: Height of the equivalent pinhole above the maze plane (mm); any height gives the same picture.
    height_mm: float = 100.0

    @property
    def focal_px(self) -> float:
        return self.height_mm * 1000.0 / self.um_per_px

    def to_image(self, x_um: np.ndarray | float, y_um: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Image-annotation coordinates (pixels from the image's top-left corner) of world points."""
        rows, _ = self.shape
        u = (np.asarray(x_um, float) - self.origin_um[0]) / self.um_per_px
        v = rows - (np.asarray(y_um, float) - self.origin_um[1]) / self.um_per_px
        return u, v

    def points(self, xy_um: np.ndarray) -> np.ndarray:
        """(n, 2) image coordinates of (n, 2) world points in micrometres."""
        xy = np.asarray(xy_um, float).reshape(-1, 2)
        u, v = self.to_image(xy[:, 0], xy[:, 1])
        return np.column_stack([u, v])

    def intrinsics(self) -> tuple[list[float], list[float], list[float]]:
        """K (3x3), R (3x3) and P (3x4), row-major, of the pinhole camera (pixel centres at integers)."""
        rows, cols = self.shape
        f = self.focal_px
        cx, cy = cols / 2.0 - 0.5, rows / 2.0 - 0.5
        k = [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]
        r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        p = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        return k, r, p

    def pose_in_maze_mm(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """Translation (mm) and rotation (x, y, z, w) of the camera's optical frame in the maze frame.

        The camera sits above the centre of the imaged area looking down: its x is the maze's x, its y the
        maze's -y (rows grow downwards), its z the maze's -z; that is a half turn about x.
        """
        rows, cols = self.shape
        cx_mm = (self.origin_um[0] + cols * self.um_per_px / 2.0) / 1000.0
        cy_mm = (self.origin_um[1] + rows * self.um_per_px / 2.0) / 1000.0
        return (cx_mm, cy_mm, self.height_mm), (1.0, 0.0, 0.0, 0.0)


def project(model: CameraModel, xyz_mm: np.ndarray) -> np.ndarray:
    """Pixel-centre coordinates of maze points (mm) through the camera's pose and P, as a viewer projects them."""
    (tx, ty, tz), _ = model.pose_in_maze_mm()
    pts = np.asarray(xyz_mm, float).reshape(-1, 3)
    cam = np.column_stack([pts[:, 0] - tx, -(pts[:, 1] - ty), -(pts[:, 2] - tz)])  # half turn about x
    p = np.asarray(model.intrinsics()[2]).reshape(3, 4)
    uvw = np.column_stack([cam, np.ones(len(cam))]) @ p.T
    return uvw[:, :2] / uvw[:, 2:3]
