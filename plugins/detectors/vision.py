"""Pure image analysis of one brightfield frame: the swarm blob and the target circles, in pixel coordinates.

Model of the image (the simulator's look, and a brightfield microscope's): a bright background under a smooth
illumination field, dark walls, a darker ribbon swarm, active targets as grey discs with a dark rim, tracked
targets as a faint rim. Everything is measured on the *ratio image* ``g / background``, where the background is
a grey-level closing (larger than the dark objects) of a coarse (1/16 scale) copy of the frame, so gradients and vignetting cancel out:

- the **swarm** is the largest blob darker than ``swarm_ratio`` (darker than the walls), whose centre and
  heading come from its second moments; its length is measured along its axis where the intensity profile
  crosses half way between the swarm's own level and the background, so blur does not shorten it;
- **active targets** are discs whose ratio lies in [``target_ratio_lo``, ``target_ratio_hi``] (their grey fill),
  opened to drop the thin bands that blurred wall and swarm edges leave in that range, kept if round and of
  the expected size;
- **tracked targets** are rings in [``ring_ratio_lo``, ``ring_ratio_hi``] that enclose a bright hole of the
  expected size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

BG_SCALE = 16
_POLAR_ANGLES = 96


@dataclass(frozen=True)
class VisionConfig:
    """Thresholds and expected sizes; lengths in pixels of the frame being analysed."""

    swarm_ratio: float = 0.22
    swarm_min_area_px: float = 20.0
    swarm_max_area_px: float = 1e9
    target_ratio_lo: float = 0.5
    target_ratio_hi: float = 0.8
    ring_ratio_lo: float = 0.7
    ring_ratio_hi: float = 0.95
    target_radius_px: float = 20.8
    target_radius_tol: float = 0.35
    target_rim_fraction: float = 0.12
    target_min_fill: float = 0.6
    open_px: int = 3
    background_px: float = 80.0
    smooth: bool = True
    detect_tracked: bool = True


@dataclass
class SwarmBlob:
    """The swarm in pixel coordinates: centre, axis angle (image axes, mod pi), length and width."""

    col: float
    row: float
    angle_img: float
    length_px: float
    width_px: float
    area_px: float
    contrast: float


@dataclass
class Circle:
    """A target circle in pixel coordinates; ``active`` False for a tracked (ring-only) target."""

    col: float
    row: float
    radius_px: float
    active: bool
    fill: float


@dataclass
class FrameAnalysis:
    """What one frame shows; ``swarm`` is None when no blob passes the swarm tests."""

    swarm: SwarmBlob | None
    circles: list[Circle] = field(default_factory=list)
    #: Every dark blob that passed the swarm's area test, largest first (for diagnostics).
    swarm_candidates: int = 0
    #: The background estimate the analysis used (reusable for the next frames of a static scene).
    background: np.ndarray | None = None


def background(gray: np.ndarray, background_px: float) -> np.ndarray:
    """The local background brightness: a grey-level closing over about ``background_px`` of a 1/16 copy.

    The copy averages whole 16 x 16 cells (the frame's last rows and columns short of a cell join the border,
    which the upscaled estimate extends); its values are at least 1, so it can divide.
    """
    rows, cols = gray.shape
    n_r, n_c = max(1, rows // BG_SCALE), max(1, cols // BG_SCALE)
    r_used, c_used = min(rows, n_r * BG_SCALE), min(cols, n_c * BG_SCALE)
    small = cv2.resize(gray[:r_used, :c_used], (n_c, n_r), interpolation=cv2.INTER_AREA)
    k = max(1, int(round(background_px / BG_SCALE))) | 1
    # A closing fills dark things narrower than the kernel and, unlike a plain maximum, keeps gradients unbiased.
    small = cv2.morphologyEx(small, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_RECT, (k, k)),
                             borderType=cv2.BORDER_REPLICATE)
    small = cv2.max(cv2.blur(small, (3, 3)), 1)
    bg = cv2.resize(small, (c_used, r_used), interpolation=cv2.INTER_LINEAR)
    if (r_used, c_used) != (rows, cols):
        bg = cv2.copyMakeBorder(bg, 0, rows - r_used, 0, cols - c_used, cv2.BORDER_REPLICATE)
    return bg


def ratio_image(gray: np.ndarray, bg: np.ndarray) -> np.ndarray:
    """``gray / bg`` scaled to 0..255 (uint8), saturating above the background; ``bg`` >= 1 (as from
    :func:`background`)."""
    return cv2.divide(gray, bg, scale=255.0)


def analyse(gray: np.ndarray, cfg: VisionConfig, exclude: np.ndarray | None = None,
            prefer: tuple[float, float] | None = None, bg: np.ndarray | None = None) -> FrameAnalysis:
    """Find the swarm and the targets in a grayscale frame.

    ``exclude`` is an optional uint8 mask (255: wall, ignore; 0: analyse); ``prefer`` the swarm's previous pixel
    position, which picks among several dark blobs of swarm size the nearest one instead of the largest; ``bg``
    a background estimate to reuse (else it is estimated from this frame and returned in the analysis).
    """
    g = cv2.blur(gray, (3, 3)) if cfg.smooth else gray
    if bg is None:
        bg = background(g, cfg.background_px)
    ratio = ratio_image(g, bg)
    if exclude is not None:
        ratio = cv2.max(ratio, exclude)
    swarm, n_cand = _find_swarm(g, bg, ratio, cfg, prefer)
    circles = _find_targets(gray, bg, ratio, cfg)
    if cfg.detect_tracked:
        circles += _find_rings(gray, bg, ratio, cfg, circles)
    return FrameAnalysis(swarm, circles, n_cand, bg)


Box = tuple[int, int, int, int]  # c0, r0, c1, r1 (ends exclusive)


def merge_boxes(boxes: list[Box], kinds: list[int] | None = None) -> list[tuple[Box, int]]:
    """Overlapping or touching boxes merged into their bounding boxes until none overlap, each with the bitwise
    or of the ``kinds`` (default 0) of the boxes it holds."""
    out = list(zip(boxes, kinds if kinds is not None else [0] * len(boxes), strict=True))
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                (a, ka), (b, kb) = out[i], out[j]
                if a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]:
                    out[i] = ((min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])), ka | kb)
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out


_SWARM, _TARGETS = 1, 2


def analyse_rois(gray: np.ndarray, bg: np.ndarray, cfg: VisionConfig, swarm_box: Box, target_boxes: list[Box],
                 exclude: np.ndarray | None = None, prefer: tuple[float, float] | None = None
                 ) -> FrameAnalysis | None:
    """:func:`analyse` restricted to boxes, with the background ``bg``: the swarm is looked for in ``swarm_box``,
    targets in ``target_boxes`` (boxes that overlap are merged and searched for both).

    Pixels inside a box are analysed as in the whole frame (the smoothing reads one pixel beyond). Returns
    None when an object found reaches within its measuring reach of a box's edge inside the frame, so it may be
    cut off, or when no swarm is in the boxes: the caller then analyses the whole frame. ``swarm_candidates``
    counts the boxes' candidates only.
    """
    rows, cols = gray.shape
    blobs: list[SwarmBlob] = []
    crops = []
    n_cand = 0
    kinds = [_SWARM] + [_TARGETS] * len(target_boxes)
    for (c0, r0, c1, r1), kind in merge_boxes([swarm_box, *target_boxes], kinds):
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, cols), min(r1, rows)
        if c1 - c0 < 4 or r1 - r0 < 4:
            continue
        p0, q0, p1, q1 = max(c0 - 1, 0), max(r0 - 1, 0), min(c1 + 1, cols), min(r1 + 1, rows)
        g = (cv2.blur(gray[q0:q1, p0:p1], (3, 3))[r0 - q0:r1 - q0, c0 - p0:c1 - p0] if cfg.smooth
             else gray[r0:r1, c0:c1])
        bg_c = bg[r0:r1, c0:c1]
        ratio = ratio_image(g, bg_c)
        if exclude is not None:
            ratio = cv2.max(ratio, exclude[r0:r1, c0:c1])
        edges = (0 if c0 == 0 else None, 0 if r0 == 0 else None,
                 c1 - c0 if c1 == cols else None, r1 - r0 if r1 == rows else None)
        if kind & _TARGETS:
            crops.append((c0, r0, c1, r1, bg_c, ratio, edges))
        if not kind & _SWARM:
            continue
        local = None if prefer is None else (prefer[0] - c0, prefer[1] - r0)
        blob, n = _find_swarm(g, bg_c, ratio, cfg, local)
        if blob is not None:
            reach = 6.0 + 0.5 * blob.width_px + 0.5 * blob.length_px
            if not _inside(blob.col, blob.row, reach, c1 - c0, r1 - r0, edges):
                return None
            blob.col += c0
            blob.row += r0
            blobs.append(blob)
        n_cand += n
    if not blobs:
        return None  # the swarm left its window (or is gone): no use looking for the targets here
    circles: list[Circle] = []
    for c0, r0, c1, r1, bg_c, ratio, edges in crops:
        gray_c = gray[r0:r1, c0:c1]
        found = _find_targets(gray_c, bg_c, ratio, cfg)
        if cfg.detect_tracked:
            found += _find_rings(gray_c, bg_c, ratio, cfg, found)
        for c in found:
            if not _inside(c.col, c.row, 1.5 * c.radius_px + 2.0, c1 - c0, r1 - r0, edges):
                return None
            c.col += c0
            c.row += r0
            circles.append(c)
    swarm = (min(blobs, key=lambda b: math.hypot(b.col - prefer[0], b.row - prefer[1])) if prefer is not None
             else max(blobs, key=lambda b: b.area_px))
    return FrameAnalysis(swarm, circles, n_cand, bg)


def _inside(col: float, row: float, reach: float, w: int, h: int, frame_edges: tuple) -> bool:
    """Whether the square of half-size ``reach`` at (col, row) stays inside a w x h box, where an edge of the box
    that is also the frame's edge (not None in ``frame_edges``: left, top, right, bottom) does not count."""
    left, top, right, bottom = frame_edges
    return ((left is not None or col - reach >= 0) and (top is not None or row - reach >= 0)
            and (right is not None or col + reach <= w - 1) and (bottom is not None or row + reach <= h - 1))


def _find_swarm(g: np.ndarray, bg: np.ndarray, ratio: np.ndarray, cfg: VisionConfig,
                prefer: tuple[float, float] | None) -> tuple[SwarmBlob | None, int]:
    _, dark = cv2.threshold(ratio, cfg.swarm_ratio * 255.0, 255, cv2.THRESH_BINARY_INV)
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cands = []
    for c in contours:
        m = cv2.moments(c)
        # Contour moments run through boundary pixel centres: add half a pixel of perimeter to the area.
        area = m["m00"] + 0.5 * cv2.arcLength(c, True)
        if m["m00"] <= 0 or not cfg.swarm_min_area_px <= area <= cfg.swarm_max_area_px:
            continue
        cands.append((area, m, c))
    if not cands:
        return None, 0
    if prefer is not None:
        area, m, c = min(cands, key=lambda t: math.hypot(t[1]["m10"] / t[1]["m00"] - prefer[0],
                                                         t[1]["m01"] / t[1]["m00"] - prefer[1]))
    else:
        area, m, c = max(cands, key=lambda t: t[0])
    col, row = m["m10"] / m["m00"], m["m01"] / m["m00"]
    mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
    angle = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    pts = c[:, 0, :].astype(float) - (col, row)
    along, across = pts @ d, pts @ n
    lo, hi = float(along.min()), float(along.max())
    width = float(across.max() - across.min()) + 1.0
    level_in = float(np.median(ratio[c[:, 0, 1], c[:, 0, 0]])) / 255.0
    inner = _swarm_level(g, bg, col, row, d, lo, hi)
    end_lo, end_hi = _profile_ends(g, bg, col, row, d, n, lo, hi, width, inner)
    length = end_hi - end_lo
    centre = np.array([col, row]) + 0.5 * (end_hi + end_lo) * d
    return SwarmBlob(float(centre[0]), float(centre[1]), angle, float(length), width, float(area),
                     1.0 - min(inner, level_in)), len(cands)


def _ratio_at(g: np.ndarray, bg: np.ndarray, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``g`` over bilinear samples of ``bg`` (edge-clamped) at fractional pixel coordinates."""
    h, w = g.shape
    c = np.clip(cols, 0, w - 1.001)
    r = np.clip(rows, 0, h - 1.001)
    c0, r0 = c.astype(np.intp), r.astype(np.intp)
    fc, fr = c - c0, r - r0
    i00 = r0 * w + c0
    i10 = i00 + w
    wts = ((1 - fc) * (1 - fr), fc * (1 - fr), (1 - fc) * fr, fc * fr)
    out = []
    for img in (g, bg):
        flat = img.ravel()
        out.append(flat[i00] * wts[0] + flat[i00 + 1] * wts[1] + flat[i10] * wts[2] + flat[i10 + 1] * wts[3])
    return out[0] / out[1]


def _swarm_level(g: np.ndarray, bg: np.ndarray, col: float, row: float, d: np.ndarray, lo: float,
                 hi: float) -> float:
    """The swarm's own ratio level: the median along the inner part of its axis."""
    s = np.linspace(0.6 * lo, 0.6 * hi, 9)
    return float(np.median(_ratio_at(g, bg, col + s * d[0], row + s * d[1])))


def _profile_ends(g: np.ndarray, bg: np.ndarray, col: float, row: float, d: np.ndarray, n: np.ndarray,
                  lo: float, hi: float, width: float, inner: float) -> tuple[float, float]:
    """Axis positions where the ratio profile crosses half way from the swarm level to the background."""
    level = 0.5 * (inner + 1.0)
    margin = 3.0 + 0.5 * width
    axes = [np.arange(0.5 * lo, lo - margin, -0.25), np.arange(0.5 * hi, hi + margin, 0.25)]
    s = np.concatenate(axes)
    offsets = np.array([-0.2, 0.0, 0.2]) * width
    cs = col + s[None, :] * d[0] + offsets[:, None] * n[0]
    rs = row + s[None, :] * d[1] + offsets[:, None] * n[1]
    profs = _ratio_at(g, bg, cs.ravel(), rs.ravel()).reshape(cs.shape).mean(axis=0)
    ends = []
    for s, prof in zip(axes, np.split(profs, [len(axes[0])]), strict=True):
        above = np.nonzero(prof >= level)[0]
        if len(above) == 0 or above[0] == 0:
            ends.append(None)
            continue
        i = above[0]
        f = (level - prof[i - 1]) / max(prof[i] - prof[i - 1], 1e-6)
        ends.append(float(s[i - 1] + f * (s[i] - s[i - 1])))
    e_lo, e_hi = ends
    # An end that reaches a wall (no crossing) borrows the other end's offset beyond the dark extent.
    if e_lo is None and e_hi is None:
        return lo - 0.5, hi + 0.5
    if e_lo is None:
        e_lo = lo - (e_hi - hi)
    if e_hi is None:
        e_hi = hi + (lo - e_lo)
    return e_lo, e_hi


def _open(mask: np.ndarray, k: int) -> np.ndarray:
    if k <= 1:
        return mask
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)


def _find_targets(gray: np.ndarray, bg: np.ndarray, ratio: np.ndarray, cfg: VisionConfig) -> list[Circle]:
    band = cv2.inRange(ratio, cfg.target_ratio_lo * 255.0, cfg.target_ratio_hi * 255.0)
    band = _open(band, cfg.open_px)
    contours, _ = cv2.findContours(band, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    fill_r = cfg.target_radius_px * (1.0 - cfg.target_rim_fraction)
    r_lo, r_hi = fill_r * (1 - cfg.target_radius_tol), cfg.target_radius_px * (1 + cfg.target_radius_tol)
    out = []
    for c in contours:
        area = cv2.contourArea(c)
        if area < cfg.target_min_fill * math.pi * r_lo * r_lo:
            continue
        (ec, er), r_enc = cv2.minEnclosingCircle(c)
        r_enc += 0.5
        area += 0.5 * cv2.arcLength(c, True)
        fill = area / (math.pi * r_enc * r_enc)
        if not (r_lo <= r_enc <= r_hi and fill >= cfg.target_min_fill):
            continue
        if fill > 0.85:
            m = cv2.moments(c)
            ec, er = m["m10"] / m["m00"], m["m01"] / m["m00"]
            r_fill = math.sqrt(area / math.pi)
        else:
            r_fill = r_enc  # partly covered (by the swarm, say): the enclosing circle is the better estimate
        r_guess = r_fill / (1.0 - cfg.target_rim_fraction)
        radius = edge_radius(gray, bg, ec, er, 0.6 * r_guess, r_guess * (1 + cfg.target_radius_tol),
                              cfg.target_rim_fraction)
        out.append(Circle(float(ec), float(er), radius, True, float(fill)))
    return out


def edge_radius(gray: np.ndarray, bg: np.ndarray, col: float, row: float, r_guess: float, r_max: float,
                rim_fraction: float) -> float:
    """Outer radius of a target centred at (col, row) from its mean radial profile (ratio to background).

    The darkest annulus (refined to a fraction of a bin) lies mid-rim, half a rim width inside the edge; blur
    widens the rim but keeps it roughly centred (a little inwards next to an active target's grey fill).
    ``r_guess`` bounds the search from below.
    """
    h, w = gray.shape
    c0, c1 = int(col - r_max) - 1, int(col + r_max) + 3
    r0, r1 = int(row - r_max) - 1, int(row + r_max) + 3
    whole = c0 >= 0 and r0 >= 0 and c1 <= w and r1 <= h
    c0, c1, r0, r1 = max(c0, 0), min(c1, w), max(r0, 0), min(r1, h)
    roi = cv2.divide(gray[r0:r1, c0:c1], bg[r0:r1, c0:c1], dtype=cv2.CV_32F)
    n_bins = int(r_max * 2.0)
    # Samples every half pixel of radius on _POLAR_ANGLES rays; parts of rays outside the frame do not count.
    size, centre = (n_bins, _POLAR_ANGLES), (col - c0, row - r0)
    flags = cv2.INTER_LINEAR + cv2.WARP_POLAR_LINEAR + cv2.WARP_FILL_OUTLIERS
    sums = cv2.warpPolar(roi, size, centre, n_bins / 2.0, flags).sum(axis=0)
    if whole:
        prof = sums / _POLAR_ANGLES
    else:
        counts = cv2.warpPolar(np.ones_like(roi), size, centre, n_bins / 2.0, flags).sum(axis=0)
        prof = sums / np.maximum(counts, 1e-3)
    lo = max(int(2.0 * r_guess), 1)
    if lo >= n_bins - 1:
        return r_guess
    i = lo + int(np.argmin(prof[lo:n_bins - 1]))
    a, b, c = prof[i - 1], prof[i], prof[i + 1]
    denom = a - 2 * b + c
    frac = 0.5 * (a - c) / denom if denom > 1e-9 else 0.0
    r_mid = (i + float(np.clip(frac, -0.5, 0.5))) / 2.0
    return r_mid / (1.0 - 0.5 * rim_fraction)


def _fit_ring(band: np.ndarray, col: float, row: float, r: float) -> tuple[float, float] | None:
    """The centre of the circle best fitting (least squares, Kasa) the ring pixels within 0.6 r to 1.3 r of a
    first guess, twice; None when the ring pixels do not go round (less than 60 % of the circumference)."""
    h, w = band.shape
    for _ in range(2):
        c0, c1 = max(int(col - 1.3 * r), 0), min(int(col + 1.3 * r) + 2, w)
        r0, r1 = max(int(row - 1.3 * r), 0), min(int(row + 1.3 * r) + 2, h)
        ys, xs = np.nonzero(band[r0:r1, c0:c1])
        xs, ys = xs + c0 - col, ys + r0 - row
        d = np.hypot(xs, ys)
        keep = (d > 0.6 * r) & (d < 1.3 * r)
        xs, ys = xs[keep], ys[keep]
        if len(xs) < 12:
            return None
        sectors = ((np.arctan2(ys, xs) + math.pi) * (20 / (2 * math.pi))).astype(np.intp) % 20
        if np.count_nonzero(np.bincount(sectors, minlength=20)) < 12:
            return None
        zs = xs * xs + ys * ys
        sx, sy = xs.sum(), ys.sum()
        sxy = float(xs @ ys)
        normal = np.array([[float(xs @ xs), sxy, sx], [sxy, float(ys @ ys), sy], [sx, sy, float(len(xs))]])
        try:
            sol = np.linalg.solve(normal, np.array([float(xs @ zs), float(ys @ zs), zs.sum()]))
        except np.linalg.LinAlgError:
            return None
        col, row = col + sol[0] / 2, row + sol[1] / 2
    return col, row


def _find_rings(gray: np.ndarray, bg: np.ndarray, ratio: np.ndarray, cfg: VisionConfig,
                found: list[Circle]) -> list[Circle]:
    band = cv2.inRange(ratio, cfg.ring_ratio_lo * 255.0, cfg.ring_ratio_hi * 255.0)
    contours, hierarchy = cv2.findContours(band, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is None:
        return []
    r_lo = cfg.target_radius_px * (1 - cfg.target_radius_tol)
    r_hi = cfg.target_radius_px * (1 + cfg.target_radius_tol)
    out = []
    for i, c in enumerate(contours):
        if hierarchy[0][i][3] < 0:
            continue  # an outer boundary; rings are recognised by their hole
        area = cv2.contourArea(c)
        if area < 0.5 * math.pi * r_lo * r_lo:
            continue
        (hc, hr), r_enc = cv2.minEnclosingCircle(c)
        if not (r_lo * 0.8 <= r_enc <= r_hi) or area / (math.pi * r_enc * r_enc) < 0.75:
            continue
        if any(math.hypot(hc - f.col, hr - f.row) < f.radius_px for f in found):
            continue
        mask = np.zeros((int(2 * r_enc) + 3, int(2 * r_enc) + 3), np.uint8)
        x0, y0 = int(hc - r_enc) - 1, int(hr - r_enc) - 1
        cv2.drawContours(mask, [c], 0, 255, -1, offset=(-x0, -y0))
        roi = ratio[max(y0, 0):y0 + mask.shape[0], max(x0, 0):x0 + mask.shape[1]]
        m = mask[max(-y0, 0):max(-y0, 0) + roi.shape[0], max(-x0, 0):max(-x0, 0) + roi.shape[1]]
        if m.sum() == 0 or float(np.median(roi[m > 0])) < cfg.ring_ratio_hi * 255.0:
            continue  # the hole is not background: a blurred edge around something dark
        mom = cv2.moments(c)
        hc, hr = mom["m10"] / mom["m00"], mom["m01"] / mom["m00"]
        r_guess = math.sqrt(area / math.pi) / (1.0 - cfg.target_rim_fraction)
        fit = _fit_ring(band, hc, hr, r_guess)
        if fit is None:
            continue
        hc, hr = fit
        radius = edge_radius(gray, bg, hc, hr, 0.6 * r_guess, r_guess * (1 + cfg.target_radius_tol),
                              cfg.target_rim_fraction)
        out.append(Circle(float(hc), float(hr), radius, False, 1.0))
    return out
