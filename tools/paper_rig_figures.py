"""The paper's Fig. 8 figures of recorded runs, measured as the paper measures them (from the detections).

    .venv/bin/python tools/paper_rig_figures.py RUN.mcap [RUN.mcap ...] [--windows 0.2 0.5 1 2] [--json]

For each recording: the distance error to the selected path from the detected swarm (``swarm`` topic, as
the paper's camera saw it) and from the simulator's ``truth``, both by swarmbus.analysis.metrics (its
``error_detected_*`` and ``error_*`` rows); the swarm speed over sliding windows (0.2 s: one or two frames apart)
from the truth and from the detections; the controller's own |e| (``command.e_um``: the detected centre's
distance to the segment it follows, eq. 8's e); the detection error (detected minus true centre,
along and across the ribbon's axis); targets tracked and when. Then the mean over the recordings.

The paper gives its Fig. 8 speed as "ranging from 0 to 43.2 um/s" without saying how it was measured; the
window at which a run's speed range matches is one reading of it (see docs/studies.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from swarmbus.analysis.metrics import compute_metrics, windowed_speed
from swarmbus.record.mcap_file import read_recording

TOPICS = {"swarm", "path", "truth", "targets", "command"}


def _speeds(t: np.ndarray, xy: np.ndarray, windows: list[float]) -> dict[str, dict[str, float]]:
    out = {}
    for w in windows:
        _, sp = windowed_speed(t, xy, w)
        if len(sp):
            out[f"{w:g}"] = {"min": float(sp.min()), "p5": float(np.percentile(sp, 5)), "p50": float(np.median(sp)),
                             "p95": float(np.percentile(sp, 95)), "max": float(sp.max()), "mean": float(sp.mean())}
    return out


def figures(path: Path, windows: list[float]) -> dict[str, Any]:
    """The Fig. 8 figures of one recording (see the module docstring)."""
    full = read_recording(path, topics=TOPICS)
    metrics = compute_metrics(full).flat()
    e_ctl = np.abs([m.data["e_um"] for m in full.topic("command")
                    if m.data.get("enabled", True) and m.data.get("e_um") is not None])
    tr = [m.data for m in full.topic("truth")]
    sw = [m.data for m in full.topic("swarm") if not m.data.get("lost")]
    t_tr = np.array([m["stamp_ns"] for m in tr], float) / 1e9
    xy_tr = np.array([[m["swarm"]["x_um"], m["swarm"]["y_um"]] for m in tr], float).reshape(-1, 2)
    t_sw = np.array([m["stamp_ns"] for m in sw], float) / 1e9
    xy_sw = np.array([[m["x_um"], m["y_um"]] for m in sw], float).reshape(-1, 2)
    # detection error: the detection of frame t against the truth at t (same stamps)
    by_stamp = {m["stamp_ns"]: m["swarm"] for m in tr}
    along, across = [], []
    for m in sw:
        s = by_stamp.get(m["stamp_ns"])
        if s is None:
            continue
        dx, dy = m["x_um"] - s["x_um"], m["y_um"] - s["y_um"]
        h = s["heading_rad"]
        along.append(dx * math.cos(h) + dy * math.sin(h))
        across.append(-dx * math.sin(h) + dy * math.cos(h))
    last = tr[-1]["targets"] if tr else []
    tracked = [t for t in last if not t["active"]]
    return {
        "file": str(path),
        "error_detections_um": {k: metrics.get(f"error_detected_{k}_um") for k in ("mean", "p95", "max")},
        "error_truth_um": {k: metrics.get(f"error_{k}_um") for k in ("mean", "p95", "max")},
        "error_controller_um": ({"mean": float(e_ctl.mean()), "p95": float(np.percentile(e_ctl, 95)),
                                 "max": float(e_ctl.max())} if len(e_ctl) else None),
        "speed_truth_um_s": _speeds(t_tr, xy_tr, windows),
        "speed_detections_um_s": _speeds(t_sw, xy_sw, windows),
        "detection_error_std_um": {"along": float(np.std(along)) if along else None,
                                   "across": float(np.std(across)) if across else None},
        "lost_frames": sum(1 for m in full.topic("swarm") if m.data.get("lost")),
        "targets_tracked": len(tracked), "targets": len(last),
        "all_tracked_s": metrics.get("all_tracked_s"), "target_changes": metrics.get("target_switches"),
    }


def _mean(values: list[Any]) -> float | None:
    v = [x for x in values if isinstance(x, (int, float)) and x is not None]
    return float(np.mean(v)) if v else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recordings", nargs="+", type=Path)
    ap.add_argument("--windows", nargs="+", type=float, default=[0.2, 0.5, 1.0, 2.0],
                    help="speed windows (s)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    rows = [figures(p, args.windows) for p in args.recordings]
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    for r in rows:
        ed, et = r["error_detections_um"], r["error_truth_um"]
        print(f"{r['file']}")
        print(f"  error from detections mean/p95/max {ed['mean']:.1f} / {ed['p95']:.1f} / {ed['max']:.1f} um; "
              f"truth {et['mean']:.1f} / {et['p95']:.1f} / {et['max']:.1f} um")
        if r["error_controller_um"]:
            ec = r["error_controller_um"]
            print(f"  controller's |e| (detections, its own segment) mean/p95/max {ec['mean']:.1f} / "
                  f"{ec['p95']:.1f} / {ec['max']:.1f} um")
        for src in ("truth", "detections"):
            sp = r[f"speed_{src}_um_s"]
            print(f"  speed ({src}) " + "; ".join(f"{w} s: min {s['min']:.1f} p5 {s['p5']:.1f} p50 {s['p50']:.1f} p95 {s['p95']:.1f}"
                                                 f" max {s['max']:.1f}" for w, s in sp.items()))
        d = r["detection_error_std_um"]
        print(f"  detection error std along {d['along']:.1f}, across {d['across']:.1f} um; lost {r['lost_frames']};"
              f" targets {r['targets_tracked']} of {r['targets']}, all by {r['all_tracked_s']}")
    if len(rows) > 1:
        print(f"mean over {len(rows)}: error from detections {_mean([r['error_detections_um']['mean'] for r in rows]):.2f}"
              f" um, truth {_mean([r['error_truth_um']['mean'] for r in rows]):.2f} um, targets "
              f"{_mean([r['targets_tracked'] for r in rows]):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
