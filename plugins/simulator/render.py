"""The simulated microscope camera: a pure function from world and state to a brightfield grayscale frame.

The frame images the whole arena [0, W] x [0, H] um. Pixel (col, row) centre is at
x = (col + 0.5) * um_per_px, y = H - (row + 0.5) * um_per_px (row 0 is the top edge). The look, which the
blob detector relies on:

- background bright (about 230 before illumination), walls dark (about 70), both with sharp edges;
- the swarm a dark ribbon (about 40): a stadium (rounded rectangle) of length ``length_um`` along
  ``heading_rad`` and width ``swarm_width_um``, with a darker core line;
- an active target a grey disc (about 150) with a dark rim (about 90) of radius ``radius_um``;
  a tracked (inactive) target only a faint rim (about 185) around background, like the paper's grey circles;
- then a Gaussian blur (``blur_px``), a multiplicative illumination gradient (brightest top-left, darker
  towards the bottom-right by the fraction ``illumination``, plus a mild vignette) and additive Gaussian
  noise (``noise_std`` grey levels). The noise comes from a seeded bank shifted by a random offset each
  frame, so a frame costs no fresh random numbers per pixel and a seed gives the same frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from swarmbus.config.world import World

BACKGROUND = 230
WALL = 70
SWARM = 40
SWARM_CORE = 20
TARGET_FILL = 150
TARGET_RIM = 90
TRACKED_RIM = 185
_SHIFT = 4  # sub-pixel bits for OpenCV drawing
_NOISE_MARGIN = 64


class SwarmLike(Protocol):
    """Anything with a swarm's pose, e.g. :class:`swarmbus.messages.Swarm`."""

    x_um: float
    y_um: float
    heading_rad: float
    length_um: float


class ShapeLike(Protocol):
    """The ribbon's shape beyond its pose, e.g. :class:`swarmbus_plugins.simulator.physics.RibbonShape`."""

    curvature_per_um: float
    end_shift_um: float
    fragments: int
    loose: int


class TargetLike(Protocol):
    """Anything with a target's circle, e.g. :class:`swarmbus.messages.Target`."""

    x_um: float
    y_um: float
    radius_um: float
    active: bool


@dataclass(frozen=True)
class RenderOptions:
    """How the camera images the arena; every length in micrometres unless the name ends in ``_px``."""

    #: Scale of the frame; the frame is round(W / um_per_px) x round(H / um_per_px) pixels.
    um_per_px: float = 5.0
    #: Standard deviation of the optical blur in pixels (0 = sharp).
    blur_px: float = 1.0
    #: Standard deviation of the additive sensor noise in grey levels (0 = none).
    noise_std: float = 2.0
    #: Fraction by which the illumination falls from the top-left to the bottom-right corner (0 = flat).
    illumination: float = 0.2
    #: Width of the rendered ribbon swarm.
    swarm_width_um: float = 60.0


def frame_shape(world: World, um_per_px: float) -> tuple[int, int]:
    """(rows, cols) of a frame of ``world`` at ``um_per_px``."""
    return int(round(world.height_um / um_per_px)), int(round(world.width_um / um_per_px))


class Camera:
    """Renders frames of one world with fixed options; caches the static wall layer and the noise bank.

    The walls are blurred and lit once; a frame redoes blur and lighting only in the patches around the
    swarm and the targets, which gives exactly the pixels a whole-frame pass would.
    """

    def __init__(self, world: World, options: RenderOptions | None = None, seed: int = 0) -> None:
        self.world = world
        self.options = options or RenderOptions()
        self.rng = np.random.default_rng(seed)
        self.shape = frame_shape(world, self.options.um_per_px)
        self._sharp = _static_layer(world, self.options.um_per_px, self.shape)
        self._canvas = self._sharp.copy()
        self._illum = _illumination(self.shape, self.options.illumination)
        self._lit = self._finish(self._sharp)
        self._margin = int(math.ceil(4 * self.options.blur_px)) + 2
        self._noise: tuple[np.ndarray, np.ndarray] | None = None
        if self.options.noise_std > 0:
            bank = np.rint(self.rng.standard_normal((self.shape[0] + _NOISE_MARGIN, self.shape[1] + _NOISE_MARGIN))
                           * self.options.noise_std)
            # Its positive and negative parts, each uint8: adding one and subtracting the other (never both at a
            # pixel) is the saturated sum with the signed noise, in two fast uint8 passes.
            self._noise = (np.clip(bank, 0, 255).astype(np.uint8), np.clip(-bank, 0, 255).astype(np.uint8))

    def _finish(self, sharp: np.ndarray, illum: np.ndarray | None = None) -> np.ndarray:
        """Blur and light a sharp image (or patch, with its patch of the illumination)."""
        img = cv2.GaussianBlur(sharp, (0, 0), self.options.blur_px) if self.options.blur_px > 0 else sharp.copy()
        illum = self._illum if illum is None else illum
        return img if illum is None else cv2.multiply(img, illum, scale=1.0 / 255.0)

    def render(self, swarm: SwarmLike | None, targets: Sequence[TargetLike] = (),
               shape: ShapeLike | None = None) -> np.ndarray:
        """A (rows, cols) uint8 frame showing the walls, the targets and the swarm (None: no swarm in view).

        Without ``shape`` the swarm is a straight stadium; with it, a ribbon bent along an arc, shifted along
        its axis, in pieces past break-up and with loose clumps beyond its shedding end (see
        :func:`_draw_ribbon`), so a detector's centre, length and heading errors come from the picture.
        """
        opt = self.options
        canvas = self._canvas
        np.copyto(canvas, self._sharp)
        boxes = []
        for t in targets:
            boxes.append(_draw_target(canvas, t, opt.um_per_px, self.world.height_um))
        if shape is not None and not (shape.curvature_per_um or shape.end_shift_um or shape.loose
                                      or shape.fragments > 1):
            shape = None  # a straight, whole ribbon: the stadium, exactly as without a shape
        if swarm is not None and shape is not None:
            boxes.append(_draw_ribbon(canvas, swarm, shape, opt.swarm_width_um, opt.um_per_px, self.world.height_um))
        elif swarm is not None:
            boxes.append(_draw_swarm(canvas, swarm, opt.swarm_width_um, opt.um_per_px, self.world.height_um))
        img = self._lit.copy()
        rows, cols = self.shape
        m = self._margin
        for c0, r0, c1, r1 in boxes:
            # the object's box plus the blur's reach is written; the patch computed has one more margin
            w0, h0, w1, h1 = max(c0 - m, 0), max(r0 - m, 0), min(c1 + m, cols), min(r1 + m, rows)
            if w0 >= w1 or h0 >= h1:
                continue
            p0, q0, p1, q1 = max(w0 - m, 0), max(h0 - m, 0), min(w1 + m, cols), min(h1 + m, rows)
            illum = None if self._illum is None else self._illum[q0:q1, p0:p1]
            patch = self._finish(canvas[q0:q1, p0:p1], illum)
            img[h0:h1, w0:w1] = patch[h0 - q0:h1 - q0, w0 - p0:w1 - p0]
        if self._noise is not None:
            dy, dx = self.rng.integers(0, _NOISE_MARGIN + 1, size=2)
            up, down = self._noise
            cv2.add(img, up[dy:dy + rows, dx:dx + cols], dst=img)
            cv2.subtract(img, down[dy:dy + rows, dx:dx + cols], dst=img)
        return img


def render_frame(world: World, swarm: SwarmLike | None, targets: Sequence[TargetLike] = (),
                 options: RenderOptions | None = None, seed: int = 0) -> np.ndarray:
    """One frame of ``world`` with ``swarm`` and ``targets`` as a (rows, cols) uint8 grayscale image.

    A convenience over :class:`Camera` for tests and tools; a node keeps one Camera, which is faster.
    """
    return Camera(world, options, seed).render(swarm, targets)


def encode_frame(image: np.ndarray, fmt: str = "jpeg", quality: int = 90) -> bytes:
    """The image compressed as JPEG (``quality`` 1-100) or PNG."""
    if fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    elif fmt == "png":
        ok, buf = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    else:
        raise ValueError(f"frame format must be 'jpeg' or 'png', not {fmt!r}")
    if not ok:
        raise RuntimeError("OpenCV failed to encode the frame")
    return buf.tobytes()


def decode_frame(data: bytes) -> np.ndarray:
    """A JPEG or PNG frame back to a grayscale uint8 image."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError("not a JPEG or PNG image")
    return img


def _static_layer(world: World, um_per_px: float, shape: tuple[int, int]) -> np.ndarray:
    occ = world.raster(um_per_px).occupancy
    if occ.shape != shape:
        raise ValueError(f"raster shape {occ.shape} differs from frame shape {shape}")
    return np.where(occ == 1, np.uint8(WALL), np.uint8(BACKGROUND)).astype(np.uint8)


def _illumination(shape: tuple[int, int], amount: float) -> np.ndarray | None:
    if amount <= 0:
        return None
    rows, cols = shape
    v = (np.arange(rows, dtype=np.float32)[:, None] + 0.5) / rows
    u = (np.arange(cols, dtype=np.float32)[None, :] + 0.5) / cols
    ramp = 1.0 - amount * (u + v) / 2.0
    vignette = 1.0 - 0.5 * amount * ((u - 0.5) ** 2 + (v - 0.5) ** 2) * 2.0
    return np.clip(ramp * vignette * 255.0, 0, 255).astype(np.uint8)


def _px(x_um: float, y_um: float, um_per_px: float, height_um: float) -> tuple[float, float]:
    """Continuous pixel coordinates for OpenCV drawing (pixel centres at integers)."""
    return x_um / um_per_px - 0.5, (height_um - y_um) / um_per_px - 0.5


def _fixed(v: float) -> int:
    return int(round(v * (1 << _SHIFT)))


Box = tuple[int, int, int, int]  # c0, r0, c1, r1 (ends exclusive) of what a drawing touched


def _box(cx: float, cy: float, half_w: float, half_h: float) -> Box:
    return (int(math.floor(cx - half_w)) - 1, int(math.floor(cy - half_h)) - 1,
            int(math.ceil(cx + half_w)) + 2, int(math.ceil(cy + half_h)) + 2)


def _draw_swarm(img: np.ndarray, swarm: SwarmLike, width_um: float, um_per_px: float, height_um: float) -> Box:
    width_um = min(width_um, swarm.length_um)
    half = max(swarm.length_um - width_um, 0.0) / 2.0
    dx, dy = half * math.cos(swarm.heading_rad), half * math.sin(swarm.heading_rad)
    a = _px(swarm.x_um - dx, swarm.y_um - dy, um_per_px, height_um)
    b = _px(swarm.x_um + dx, swarm.y_um + dy, um_per_px, height_um)
    pa, pb = (_fixed(a[0]), _fixed(a[1])), (_fixed(b[0]), _fixed(b[1]))
    thick = max(1, int(round(width_um / um_per_px)))
    cv2.line(img, pa, pb, SWARM, thickness=thick, lineType=cv2.LINE_AA, shift=_SHIFT)
    cv2.line(img, pa, pb, SWARM_CORE, thickness=max(1, thick // 3), lineType=cv2.LINE_AA, shift=_SHIFT)
    cx, cy = _px(swarm.x_um, swarm.y_um, um_per_px, height_um)
    reach = (half + width_um) / um_per_px
    return _box(cx, cy, reach, reach)


def ribbon_centreline(swarm: SwarmLike, shape: ShapeLike, n: int = 24) -> np.ndarray:
    """Points (um, shape (n, 2)) of the ribbon's centre line: an arc of the shape's curvature through the
    swarm centre, tangent to the heading there, shifted by ``end_shift_um`` along itself."""
    half = max(swarm.length_um, 1.0) / 2.0
    s = np.linspace(-half, half, n) + shape.end_shift_um
    k = shape.curvature_per_um
    h = swarm.heading_rad
    if abs(k) < 1e-9:
        along, across = s, np.zeros_like(s)
    else:
        along, across = np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k
    return np.stack([swarm.x_um + along * math.cos(h) - across * math.sin(h),
                     swarm.y_um + along * math.sin(h) + across * math.cos(h)], axis=1)


def _draw_ribbon(img: np.ndarray, swarm: SwarmLike, shape: ShapeLike, width_um: float, um_per_px: float,
                 height_um: float) -> Box:
    """The ribbon as a thick polyline along its bent centre line: in ``fragments`` pieces with gaps of a
    width between (past break-up), and ``loose`` clumps beyond the tail end when it sheds (shift > 0)."""
    width_um = min(width_um, swarm.length_um)
    line = ribbon_centreline(swarm, shape, 25)
    thick = max(1, int(round(width_um / um_per_px)))
    cut = width_um / 2.0  # the stadium's caps: the drawn line ends half a width in from each end
    seg = np.hypot(*np.diff(line, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = arc[-1]
    pieces = max(1, int(shape.fragments))
    gap = width_um if pieces > 1 else 0.0
    piece_len = (total - 2 * cut - gap * (pieces - 1)) / pieces
    for i in range(pieces):
        a0 = cut + i * (piece_len + gap)
        a1 = a0 + max(piece_len, 0.0)
        xs = np.interp(np.linspace(a0, a1, 12), arc, line[:, 0])
        ys = np.interp(np.linspace(a0, a1, 12), arc, line[:, 1])
        px = np.array([[_fixed(u) for u in _px(x, y, um_per_px, height_um)] for x, y in zip(xs, ys, strict=True)],
                      np.int32)
        cv2.polylines(img, [px], False, SWARM, thickness=thick, lineType=cv2.LINE_AA, shift=_SHIFT)
        cv2.polylines(img, [px], False, SWARM_CORE, thickness=max(1, thick // 3), lineType=cv2.LINE_AA,
                      shift=_SHIFT)
    end = line[0] if shape.end_shift_um >= 0 else line[-1]
    away = (line[0] - line[1]) if shape.end_shift_um >= 0 else (line[-1] - line[-2])
    away = away / max(float(np.hypot(*away)), 1e-9)
    r_px = max(1, int(round(0.25 * width_um / um_per_px)))
    for j in range(int(shape.loose)):
        x, y = end + away * (0.5 * width_um + (j + 1) * 0.8 * width_um)
        c = _px(float(x), float(y), um_per_px, height_um)
        cv2.circle(img, (_fixed(c[0]), _fixed(c[1])), _fixed(r_px), SWARM, thickness=-1, lineType=cv2.LINE_AA,
                   shift=_SHIFT)
    cx, cy = _px(swarm.x_um, swarm.y_um, um_per_px, height_um)
    reach = (swarm.length_um / 2.0 + abs(shape.end_shift_um) + 4.0 * width_um) / um_per_px
    return _box(cx, cy, reach, reach)


def _draw_target(img: np.ndarray, target: TargetLike, um_per_px: float, height_um: float) -> Box:
    cx, cy = _px(target.x_um, target.y_um, um_per_px, height_um)
    centre = (_fixed(cx), _fixed(cy))
    r_px = target.radius_um / um_per_px
    rim = max(1.0, 0.12 * r_px)
    outer, inner = _fixed(r_px), _fixed(max(r_px - rim, 0.0))
    if target.active:
        cv2.circle(img, centre, outer, TARGET_RIM, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
        cv2.circle(img, centre, inner, TARGET_FILL, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
        return _box(cx, cy, r_px, r_px)
    else:
        # A ring over whatever lies beneath: drawn on a copy of the target's patch and blended back.
        rows, cols = img.shape
        c0, r0 = max(int(cx - r_px) - 2, 0), max(int(cy - r_px) - 2, 0)
        c1, r1 = min(int(cx + r_px) + 3, cols), min(int(cy + r_px) + 3, rows)
        if c0 >= c1 or r0 >= r1:
            return (0, 0, 0, 0)
        patch = img[r0:r1, c0:c1]
        local = (_fixed(cx - c0), _fixed(cy - r0))
        ring = patch.copy()
        cv2.circle(ring, local, outer, TRACKED_RIM, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
        mask = np.zeros(patch.shape, np.uint8)
        cv2.circle(mask, local, inner, 255, thickness=-1, lineType=cv2.LINE_AA, shift=_SHIFT)
        inside = mask > 127
        ring[inside] = patch[inside]
        patch[:] = ring
        return _box(cx, cy, r_px, r_px)
