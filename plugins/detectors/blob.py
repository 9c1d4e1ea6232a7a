"""The `blob` detector node: OpenCV analysis of each camera frame into the swarm and the targets."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from swarmbus_plugins.detectors.calibration import FLIPS, Calibration
from swarmbus_plugins.detectors.tracking import TargetTracker, resolve_heading
from swarmbus_plugins.detectors.vision import (
    Box,
    FrameAnalysis,
    VisionConfig,
    analyse,
    analyse_rois,
    background,
    ratio_image,
)
from swarmbus_plugins.prediction import Arena

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Frame, Swarm, Target, Targets
from swarmbus.contract.plugin import Plugin, param


@dataclass
class BlobParams:
    um_per_px: float = param(0.0, "Frame scale in um per pixel; 0 takes the world's width over the frame's columns", ge=0)
    origin_um: list[float] = param([0.0, 0.0], "World position of the frame's bottom-left corner, [x, y] in um")
    flip: str = param("none", "Mirroring of the camera image before the frame convention applies", choices=FLIPS)
    swarm_ratio: float = param(0.22, "A swarm pixel is darker than this fraction of the local background", ge=0, le=1)
    swarm_length_um: float = param(200.0, "Expected swarm length, for the confidence", ge=1)
    swarm_min_area_um2: float = param(2000.0, "Smallest dark blob taken for the swarm", ge=0)
    swarm_max_area_um2: float = param(60000.0, "Largest dark blob taken for the swarm", ge=0)
    min_confidence: float = param(0.3, "Below this confidence the swarm is reported lost", ge=0, le=1)
    heading_mode: str = param("continuous", "Resolving the ribbon's pi ambiguity: 'continuous' with the last "
                              "heading, or 'axis' in [-pi/2, pi/2)", choices=("continuous", "axis"))
    target_radius_um: float = param(104.0, "Expected target radius (the paper's targets are 208 um across)", ge=1)
    target_radius_tol: float = param(0.35, "Accepted relative deviation of a target's radius", ge=0, le=1)
    target_rim_fraction: float = param(0.12, "Width of a target's dark rim as a fraction of its radius", ge=0, le=0.5)
    target_ratio_lo: float = param(0.5, "Darkest ratio to background of an active target's grey fill", ge=0, le=1)
    target_ratio_hi: float = param(0.8, "Brightest ratio to background of an active target's grey fill", ge=0, le=1)
    target_min_fill: float = param(0.6, "Smallest fraction of its enclosing circle a target blob must fill", ge=0, le=1)
    ring_ratio_lo: float = param(0.7, "Darkest ratio of a tracked target's faint rim", ge=0, le=1)
    ring_ratio_hi: float = param(0.95, "Brightest ratio of a tracked target's faint rim", ge=0, le=1)
    detect_tracked: bool = param(True, "Also report tracked (inactive) targets, seen as faint rings")
    target_gate_um: float = param(100.0, "Largest frame-to-frame move that keeps a target's id", ge=0)
    target_coast_frames: int = param(5, "Frames an unseen target is kept at least (at its predicted position)", ge=0)
    target_drop_s: float = param(3.0, "Seconds an unseen target is kept at its prediction (with growing "
                                 "uncertainty) before it is dropped; also at least target_coast_frames frames", ge=0)
    target_meas_std_um: float = param(3.0, "Standard deviation of a detected target centre, for the velocity "
                                      "filter", ge=0.01)
    target_accel_q: float = param(1.0, "Process noise of the constant-velocity filter, (um/s^2)^2/Hz", ge=0)
    target_bounce: bool = param(True, "Predict targets between frames with bounces off the world's walls "
                                "(needs the profile's [world]); false predicts straight lines")
    open_um: float = param(15.0, "Morphological opening that removes blurred edges from the target mask", ge=0)
    background_um: float = param(400.0, "Scale of the background estimate; larger than walls are thick", ge=1)
    walls: str = param("none", "Walls to ignore: 'none', 'world' (the profile's world), 'reference' "
                       "(dark parts of reference_image)", choices=("none", "world", "reference"))
    reference_image: str = param("", "Image of the empty arena for walls = 'reference' (same scale as frames)")
    wall_ratio: float = param(0.45, "A reference pixel darker than this fraction of background is wall", ge=0, le=1)
    wall_margin_um: float = param(10.0, "Margin around ignored walls", ge=0)
    search_every: int = param(10, "Frames between whole-frame searches (which also re-estimate the background); "
                              "in between only windows around the last detections are analysed; 0 or 1 = every "
                              "frame is searched whole", ge=0)
    window_margin_um: float = param(60.0, "Margin of those windows: the largest move between two frames", ge=0)
    frame_timeout_s: float = param(0.0, "Wall clock: report the swarm lost when no frame came for this long (a "
                                   "camera unplugged or stalled); needs the node's rate_hz > 0; 0 = off", ge=0)


def vision_config(p: BlobParams, um_per_px: float) -> VisionConfig:
    """The detector's thresholds and sizes in the pixels of frames at ``um_per_px``."""
    px = 1.0 / um_per_px
    return VisionConfig(
        swarm_ratio=p.swarm_ratio, swarm_min_area_px=p.swarm_min_area_um2 * px * px,
        swarm_max_area_px=p.swarm_max_area_um2 * px * px, target_ratio_lo=p.target_ratio_lo,
        target_ratio_hi=p.target_ratio_hi, ring_ratio_lo=p.ring_ratio_lo, ring_ratio_hi=p.ring_ratio_hi,
        target_radius_px=p.target_radius_um * px, target_radius_tol=p.target_radius_tol,
        target_rim_fraction=p.target_rim_fraction, target_min_fill=p.target_min_fill,
        open_px=int(round(p.open_um * px)) | 1, background_px=p.background_um * px,
        detect_tracked=p.detect_tracked)


class BlobDetector(Plugin):
    """Detects the swarm and the targets in camera frames with OpenCV.

    Model: a brightfield frame, bright background under smooth illumination, dark walls, a darker ribbon
    swarm, active targets as grey discs with a dark rim and tracked targets as a faint rim. The frame is
    divided by a local background estimate (a maximum filter of width ``background_um`` on a 1/16 copy), so
    illumination gradients cancel and every threshold is a fraction of the background.

    Swarm: the dark blob (ratio below ``swarm_ratio``) between ``swarm_min_area_um2`` and
    ``swarm_max_area_um2``, the one nearest the last detection or else the largest. Centre and axis come from
    its second moments; the length is where the intensity profile along the axis rises half way to the
    background, so blur does not shorten it. The heading of a ribbon is only known modulo pi:
    ``heading_mode = "continuous"`` picks the direction closer to the last reported heading (the first
    detection starts in [-pi/2, pi/2)), ``"axis"`` always reports [-pi/2, pi/2). Confidence is
    min(l/l_exp, l_exp/l) for the measured length l against ``swarm_length_um``, halved when several blobs
    qualify; below ``min_confidence``, or with no blob, the swarm is published with ``lost = True`` and
    ``confidence`` 0 or the low value, keeping the last detected pose (not a measurement).

    Targets: active ones are round blobs in the grey-fill range [``target_ratio_lo``, ``target_ratio_hi``]
    after an opening of ``open_um``, filling at least ``target_min_fill`` of their enclosing circle, of
    radius ``target_radius_um`` within ``target_radius_tol``; tracked ones (``detect_tracked``) are rings in
    [``ring_ratio_lo``, ``ring_ratio_hi``] around a bright hole. The radius is measured at the rim (the
    darkest annulus of the radial profile, ``target_rim_fraction`` of the radius wide). Ids stay stable by
    nearest-neighbour association within ``target_gate_um`` (a target missing for up to
    ``target_coast_frames`` frames keeps its id and its predicted position); once seen tracked a target stays
    inactive. Velocities come from a constant-velocity Kalman filter per target (measurement std
    ``target_meas_std_um``, process noise ``target_accel_q``) whose prediction bounces off the world's walls
    (``target_bounce``); every target carries its velocity and the standard deviations of position and velocity.
    A target unseen for a while is reported at its prediction with growing uncertainty and ``unseen_s`` > 0,
    and dropped after ``target_drop_s`` (and at least ``target_coast_frames`` frames).

    Speed: a whole frame is searched, and the background estimated, every ``search_every`` frames; the frames
    in between analyse only windows around the last swarm and the known targets (grown by
    ``window_margin_um``) with the last background, as the walls and the illumination are static. A frame
    falls back to the whole-frame search when the swarm is not in its window, when something found reaches a
    window's edge, or when a target seen in the last frame is missing, so windows change the cost, not the
    result; new targets appear at the next whole-frame search. In window frames the confidence's halving for
    several blobs counts the blobs in the windows.

    Calibration: pixel (col, row) centre maps to x = (col + 0.5) * um_per_px, y = H - (row + 0.5) *
    um_per_px, H the frame height in um, after the optional ``flip`` of the image and before adding
    ``origin_um``. ``walls = "world"`` or ``"reference"`` masks walls (grown by ``wall_margin_um``) out of
    the analysis for rigs whose walls are as dark as the swarm; the simulator's walls are told apart by
    their grey level and need no mask.

    Camera silence: with ``frame_timeout_s`` (and a ``rate_hz`` for the node's ticks) a camera that stops
    delivering gets the swarm reported lost once, so the controller switches the field off at once rather
    than acting on the last position; detection resumes with the next frame.
    """

    name = "blob"
    kind = "detector"
    Params = BlobParams
    inputs = ("frame",)
    outputs = ("swarm", "targets")

    @classmethod
    def check_config(cls, params: BlobParams, world: Any) -> list[str]:
        """What the first frame would refuse: no scale without a world, a bad origin, walls from a world that
        is not there, or an unreadable reference image."""
        if params.um_per_px <= 0 and world is None:
            raise SwarmbusError("um_per_px is 0 (take the scale from the world) but the profile has no [world]; "
                                "set um_per_px to the camera's scale")
        if len(params.origin_um) != 2:
            raise SwarmbusError(f"origin_um must be [x, y] in um, not {params.origin_um}")
        if params.walls == "world" and world is None:
            raise SwarmbusError("walls is 'world' but the profile has no [world]")
        if params.walls == "reference" and (not params.reference_image
                                            or cv2.imread(params.reference_image, cv2.IMREAD_GRAYSCALE) is None):
            raise SwarmbusError(f"reference_image {params.reference_image!r} is not a readable image; walls = "
                                f"'reference' needs a frame of the empty arena")
        return []

    def __init__(self, params: BlobParams, node: Any) -> None:
        super().__init__(params, node)
        # The target association's solver takes 0.3 s to import: do it at start, not on the first frame
        # with targets, where it would stall the loop once.
        import scipy.optimize  # noqa: F401

        self.tracker = TargetTracker(params.target_gate_um, params.target_coast_frames, params.target_drop_s,
                                     params.target_meas_std_um, params.target_accel_q)
        self._shape: tuple[int, int] | None = None
        self.calibration: Calibration | None = None
        self._config: VisionConfig | None = None
        self._exclude: np.ndarray | None = None
        self._last: Swarm | None = None
        self._last_px: tuple[float, float] | None = None
        self._last_size_px = (0.0, 0.0)
        self._bg: np.ndarray | None = None
        self._since_search = 0
        self._last_frame_ns = node.now_ns()
        self._silent = False

    def on_tick(self, now_ns: int) -> None:
        """Report the swarm lost once when frames stopped for ``frame_timeout_s`` (the camera's silence)."""
        timeout = self.params.frame_timeout_s
        if timeout <= 0 or self._silent or now_ns - self._last_frame_ns < timeout * 1e9:
            return
        self._silent = True
        self.node.log.error("no camera frame for %.1f s: the swarm is reported lost until frames return", timeout)
        self.node.publish("swarm", Swarm(stamp_ns=now_ns, lost=True))

    def on_message(self, topic: str, msg: Any) -> None:
        if topic != "frame":
            return
        frame: Frame = msg
        self._last_frame_ns = self.node.now_ns()
        if self._silent:
            self._silent = False
            self.node.log.info("camera frames are back")
        gray = cv2.imdecode(np.frombuffer(frame.image_bytes(), np.uint8), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            self.node.log.warning("frame %s/%s is not a decodable %s image; skipped", frame.source, frame.seq,
                                  frame.format)
            return
        swarm, targets = self.detect(gray, frame.stamp_ns)
        self.node.publish("swarm", swarm, parents=[frame])
        self.node.publish("targets", targets, parents=[frame])

    def detect(self, gray: np.ndarray, stamp_ns: int) -> tuple[Swarm, Targets]:
        """The swarm and targets in one grayscale frame (also usable without a bus)."""
        if gray.shape != self._shape:
            self._configure(gray.shape)
        cal, cfg = self.calibration, self._config
        assert cal is not None and cfg is not None
        found = self._analyse(gray, cal, cfg, stamp_ns)
        if found.swarm is not None:
            self._last_size_px = (found.swarm.length_px, found.swarm.width_px)
        swarm = self._swarm_message(found.swarm, found.swarm_candidates, cal, stamp_ns)
        circles = []
        for c in found.circles:
            x, y = cal.to_um(c.col, c.row)
            circles.append((float(x), float(y), c.radius_px * cal.um_per_px, c.active))
        tracks = self.tracker.update(circles, stamp_ns)
        targets = Targets(stamp_ns=stamp_ns, targets=[
            Target(id=t.id, x_um=t.x_um, y_um=t.y_um, radius_um=t.radius_um, active=t.active,
                   vx_um_s=t.vx_um_s, vy_um_s=t.vy_um_s, pos_std_um=t.pos_std_um, vel_std_um_s=t.vel_std_um_s,
                   unseen_s=t.unseen_s) for t in tracks])
        return swarm, targets

    def _analyse(self, gray: np.ndarray, cal: Calibration, cfg: VisionConfig, stamp_ns: int) -> FrameAnalysis:
        """Windows around the last detections when they suffice, else the whole frame."""
        p = self.params
        self._since_search += 1
        if self._bg is not None and self._last_px is not None and self._since_search < p.search_every:
            swarm_box, target_boxes = self._windows(cal, stamp_ns)
            found = analyse_rois(gray, self._bg, cfg, swarm_box, target_boxes, self._exclude, self._last_px)
            if found is not None and found.swarm is not None and not self._target_missing(found, cal, stamp_ns):
                return found
        self._since_search = 0
        found = analyse(gray, cfg, self._exclude, prefer=self._last_px)
        self._bg = found.background
        return found

    def _windows(self, cal: Calibration, stamp_ns: int) -> tuple[Box, list[Box]]:
        """The window around the last swarm and those around the known targets' predicted positions."""
        margin = self.params.window_margin_um / cal.um_per_px
        assert self._last_px is not None
        col, row = self._last_px
        length, width = self._last_size_px
        h = 0.5 * length + width + 6.0 + margin
        swarm_box = (int(col - h), int(row - h), int(col + h) + 2, int(row + h) + 2)
        boxes = []
        for t, x, y in self.tracker.predicted(stamp_ns):
            c, r = cal.to_px(x, y)
            h = 1.6 * t.radius_um / cal.um_per_px + 2.0 + margin
            boxes.append((int(c - h), int(r - h), int(c + h) + 2, int(r + h) + 2))
        return swarm_box, boxes

    def _target_missing(self, found: FrameAnalysis, cal: Calibration, stamp_ns: int) -> bool:
        """Whether a target seen in the last frame has no circle near its prediction."""
        gate = self.params.target_gate_um / cal.um_per_px
        for t, x, y in self.tracker.predicted(stamp_ns):
            if t.missed:
                continue
            c, r = cal.to_px(x, y)
            if not any(math.hypot(f.col - c, f.row - r) <= gate for f in found.circles):
                return True
        return False

    def _swarm_message(self, blob: Any, n_cand: int, cal: Calibration, stamp_ns: int) -> Swarm:
        p = self.params
        last = self._last
        if blob is not None:
            length = blob.length_px * cal.um_per_px
            confidence = min(length / p.swarm_length_um, p.swarm_length_um / max(length, 1e-9))
            if n_cand > 1:
                confidence *= 0.5
            if confidence >= p.min_confidence:
                x, y = cal.to_um(blob.col, blob.row)
                previous = last.heading_rad if last is not None and not last.lost else None
                heading = resolve_heading(cal.angle_to_world(blob.angle_img), previous, p.heading_mode)
                swarm = Swarm(stamp_ns=stamp_ns, x_um=float(x), y_um=float(y), heading_rad=heading,
                              length_um=length, confidence=confidence, lost=False)
                self._last, self._last_px = swarm, (blob.col, blob.row)
                return swarm
        else:
            confidence = 0.0
        self._last_px = None
        if last is None:
            return Swarm(stamp_ns=stamp_ns, confidence=confidence, lost=True)
        return Swarm(stamp_ns=stamp_ns, x_um=last.x_um, y_um=last.y_um, heading_rad=last.heading_rad,
                     length_um=last.length_um, confidence=confidence, lost=True)

    def _configure(self, shape: tuple[int, int]) -> None:
        p = self.params
        um_per_px = p.um_per_px
        world = self.node.world
        if um_per_px <= 0:
            if world is None:
                raise SwarmbusError(f"node {self.node.name}: params.um_per_px is 0 (take the scale from the world) "
                                    f"but the profile has no [world]; set um_per_px to the camera's scale.")
            um_per_px = world.width_um / shape[1]
        if len(p.origin_um) != 2:
            raise SwarmbusError(f"node {self.node.name}: params.origin_um must be [x, y] in um, not {p.origin_um}.")
        self._shape = shape
        self.calibration = cal = Calibration(um_per_px, shape, (p.origin_um[0], p.origin_um[1]), p.flip)
        self._config = vision_config(p, um_per_px)
        self._exclude = self._wall_mask(cal, world)
        if p.target_bounce and world is not None:
            self.tracker.arena = Arena(world)

    def _wall_mask(self, cal: Calibration, world: Any) -> np.ndarray | None:
        p = self.params
        rows, cols = cal.shape
        if p.walls == "none":
            return None
        if p.walls == "world":
            if world is None:
                raise SwarmbusError(f"node {self.node.name}: params.walls is 'world' but the profile has no [world].")
            mask = np.zeros((rows, cols), np.uint8)
            for poly in world.walls:
                c, r = cal.to_px(poly[:, 0], poly[:, 1])
                pts = np.rint(np.stack([c, r], axis=1) * 16).astype(np.int32)
                cv2.fillPoly(mask, [pts], 255, lineType=cv2.LINE_8, shift=4)
        else:
            path = Path(p.reference_image)
            ref = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if p.reference_image else None
            if ref is None:
                raise SwarmbusError(f"node {self.node.name}: params.reference_image {p.reference_image!r} is not a "
                                    f"readable image; walls = 'reference' needs a frame of the empty arena.")
            if ref.shape != (rows, cols):
                raise SwarmbusError(f"node {self.node.name}: params.reference_image is {ref.shape[1]}x{ref.shape[0]} "
                                    f"pixels but frames are {cols}x{rows}; use a reference from the same camera.")
            ratio = ratio_image(ref, background(ref, p.background_um / cal.um_per_px))
            mask = np.where(ratio < p.wall_ratio * 255, 255, 0).astype(np.uint8)
        mask = np.where(mask > 0, 255, 0).astype(np.uint8)
        k = 2 * int(math.ceil(p.wall_margin_um / cal.um_per_px)) + 1
        return cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) if k > 1 else mask
