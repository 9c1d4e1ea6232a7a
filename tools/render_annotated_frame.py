"""Render one camera frame of a recording with its ImageAnnotations drawn on it, as Foxglove's Image panel shows it.

    python tools/render_annotated_frame.py runs/demo-*.mcap -o docs/figures/annotated-frame.png --time 40

Reads the recording with swarmbus's reader, takes the last ``frame`` at or before ``--time`` simulated seconds
(the last frame without it), decodes its JPEG with OpenCV, and draws the ``annotations`` message stamped with
that frame's timestamp (else the latest one before it) by Foxglove's rules: circles by centre and diameter,
points as points, line loops (filled with ``fill_color``), strips or lists, texts on their background, in
image pixels from the top-left corner of the top-left pixel. ``--scale`` enlarges the picture first so thin
lines and labels stay legible.
"""

from __future__ import annotations

import argparse
import base64
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from swarmbus.record.mcap_file import read_recording

POINTS, LINE_LOOP, LINE_STRIP, LINE_LIST = 1, 2, 3, 4
SHIFT = 4  # OpenCV's sub-pixel drawing: coordinates in 1/16 px


def _bgr(color: dict[str, float]) -> tuple[int, int, int]:
    return int(color["b"] * 255), int(color["g"] * 255), int(color["r"] * 255)


def _fixed(x: float, y: float, scale: float) -> tuple[int, int]:
    return int(round(x * scale * (1 << SHIFT))), int(round(y * scale * (1 << SHIFT)))


def _blend(image: np.ndarray, layer: np.ndarray, mask: np.ndarray, alpha: float) -> None:
    if alpha >= 0.999:
        image[mask] = layer[mask]
    elif alpha > 0:
        image[mask] = (image[mask] * (1 - alpha) + layer[mask] * alpha).astype(np.uint8)


def _draw(image: np.ndarray, alpha: float, paint: Any) -> None:
    """Paint on a copy and blend it in with ``alpha`` (Foxglove colours carry an alpha)."""
    layer = image.copy()
    paint(layer)
    mask = np.any(layer != image, axis=2)
    _blend(image, layer, mask, alpha)


def draw_annotations(image: np.ndarray, notes: dict[str, Any], scale: float) -> np.ndarray:
    """``image`` (BGR, already scaled by ``scale``) with a ``foxglove.ImageAnnotations`` message drawn on it."""
    points = notes.get("points", [])
    i = 0
    while i < len(points):
        p = points[i]
        pts = np.array([_fixed(q["x"], q["y"], scale) for q in p["points"]], np.int32)
        i += 1
        if len(pts) == 0:
            continue
        thick = max(1, int(round(p.get("thickness", 1.0) * scale)))
        colour, kind = p["outline_color"], p["type"]
        fill = p.get("fill_color", {"a": 0.0})
        if kind == LINE_LOOP and fill.get("a", 0.0) > 0:
            # Consecutive loops of one fill are one translucent layer (pieces of a region show no seams).
            polys = [pts]
            while (i < len(points) and points[i]["type"] == LINE_LOOP and points[i].get("fill_color") == fill
                   and points[i]["outline_color"].get("a", 1.0) == 0 and colour.get("a", 1.0) == 0):
                polys.append(np.array([_fixed(q["x"], q["y"], scale) for q in points[i]["points"]], np.int32))
                i += 1
            _draw(image, fill["a"], lambda im, polys=polys, fill=fill: cv2.fillPoly(
                im, polys, _bgr(fill), cv2.LINE_8, SHIFT))
        if colour.get("a", 1.0) == 0:
            continue
        if kind in (LINE_LOOP, LINE_STRIP):
            _draw(image, colour.get("a", 1.0), lambda im, pts=pts, kind=kind, colour=colour, thick=thick: cv2.polylines(
                im, [pts], kind == LINE_LOOP, _bgr(colour), thick, cv2.LINE_AA, SHIFT))
        elif kind == LINE_LIST:
            def segments(im: np.ndarray, pts: np.ndarray = pts, colour: dict = colour, thick: int = thick) -> None:
                for a, b in zip(pts[0::2], pts[1::2], strict=False):
                    cv2.line(im, tuple(a), tuple(b), _bgr(colour), thick, cv2.LINE_AA, SHIFT)
            _draw(image, colour.get("a", 1.0), segments)
        else:
            def dots(im: np.ndarray, pts: np.ndarray = pts, colour: dict = colour, thick: int = thick) -> None:
                for a in pts:
                    cv2.circle(im, tuple(a), thick << SHIFT, _bgr(colour), -1, cv2.LINE_AA, SHIFT)
            _draw(image, colour.get("a", 1.0), dots)
    for c in notes.get("circles", []):
        centre = _fixed(c["position"]["x"], c["position"]["y"], scale)
        radius = int(round(c["diameter"] / 2 * scale * (1 << SHIFT)))
        if c["fill_color"].get("a", 0.0) > 0:
            _draw(image, c["fill_color"]["a"], lambda im, centre=centre, radius=radius, c=c: cv2.circle(
                im, centre, radius, _bgr(c["fill_color"]), -1, cv2.LINE_AA, SHIFT))
        thick = max(1, int(round(c["thickness"] * scale)))
        _draw(image, c["outline_color"].get("a", 1.0), lambda im, centre=centre, radius=radius, c=c, thick=thick:
              cv2.circle(im, centre, radius, _bgr(c["outline_color"]), thick, cv2.LINE_AA, SHIFT))
    for t in notes.get("texts", []):
        font_scale = t.get("font_size", 12.0) * scale / 22.0
        (w, h), base = cv2.getTextSize(t["text"], cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1)
        x, y = int(t["position"]["x"] * scale), int(t["position"]["y"] * scale)
        bg = t.get("background_color", {"a": 0.0})
        if bg.get("a", 0.0) > 0:
            _draw(image, bg["a"], lambda im, x=x, y=y, w=w, h=h, base=base, bg=bg: cv2.rectangle(
                im, (x - 2, y - h - 3), (x + w + 2, y + base), _bgr(bg), -1))
        cv2.putText(image, t["text"], (x, y), cv2.FONT_HERSHEY_SIMPLEX, font_scale, _bgr(t["text_color"]), 1,
                    cv2.LINE_AA)
    return image


def _ns(stamp: dict[str, int]) -> int:
    return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nsec"])


def annotated_frame(recording: str | Path, at_s: float | None = None, scale: float = 2.0) -> np.ndarray:
    """The picture Foxglove's Image panel shows of ``recording`` at ``at_s`` simulated seconds (BGR)."""
    rec = read_recording(recording, topics={"frame", "annotations"})
    frames, notes = rec.topic("frame"), rec.topic("annotations")
    if not frames:
        raise SystemExit(f"{recording}: no 'frame' messages; record the camera's frames to render one.")
    if not notes:
        raise SystemExit(f"{recording}: no 'annotations' messages; run the scene tool ([nodes.scene] plugin = "
                         f"\"scene\") to annotate the frames.")
    if at_s is not None:
        frames = [f for f in frames if _ns(f.data["timestamp"]) <= at_s * 1e9] or frames[:1]
    frame = frames[-1]
    stamp = _ns(frame.data["timestamp"])
    # The scene tool stamps its annotations with the frame they were drawn for.
    chosen = ([n for n in notes if n.stamp_ns == stamp] or [n for n in notes if n.stamp_ns <= stamp] or notes)[-1]
    gray = cv2.imdecode(np.frombuffer(base64.b64decode(frame.data["data"]), np.uint8), cv2.IMREAD_COLOR)
    image = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
    draw_annotations(image, chosen.data, scale)
    label = f"t = {stamp / 1e9:.1f} s (sim)   frame {frame.data.get('seq', '?')}"
    cv2.putText(image, label, (8, image.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.55 * scale / 2, (20, 20, 20), 1,
                cv2.LINE_AA)
    return image


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help="MCAP recording with 'frame' and 'annotations' (the scene tool's)")
    ap.add_argument("-o", "--output", default="annotated-frame.png", help="PNG to write")
    ap.add_argument("--time", type=float, default=None, help="simulated seconds of the frame (default: the last)")
    ap.add_argument("--scale", type=float, default=2.0, help="enlargement of the frame before drawing")
    args = ap.parse_args(argv)
    image = annotated_frame(args.recording, args.time, args.scale)
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(args.output, image, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        print(f"{args.output}: cannot write the PNG", file=sys.stderr)
        return 1
    print(f"{args.output}: {image.shape[1]} x {image.shape[0]} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
