"""How well the detector's targets predict the truth: the error of a bounce prediction made from each
``targets`` message, ``horizon`` seconds later, against the simulator's ``truth``.

Every ``every_s`` seconds of ``targets`` messages, each active detected target is matched to the nearest
active true target (within ``match_um``), predicted ``h`` seconds ahead with :func:`.bounce.trajectory`
from the detected position and velocity, and compared with that true target's position at the truth sample
nearest t + h. Pairs whose true target is tracked before t + h (it stops then) are left out.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .bounce import Arena, trajectory


def prediction_errors(arena: Arena, targets_msgs: Sequence[dict], truth_msgs: Sequence[dict], horizon_s: float,
                      every_s: float = 1.0, match_um: float = 50.0) -> np.ndarray:
    """Prediction errors (um) over ``horizon_s`` of the detected targets against the truth (see the module)."""
    truth = sorted(truth_msgs, key=lambda d: d["stamp_ns"])
    t_ns = np.array([m["stamp_ns"] for m in truth], dtype=np.int64)
    errs: list[float] = []
    next_ns = None
    for msg in sorted(targets_msgs, key=lambda d: d["stamp_ns"]):
        stamp = int(msg["stamp_ns"])
        if next_ns is not None and stamp < next_ns:
            continue
        next_ns = stamp + int(every_s * 1e9)
        k0 = int(np.searchsorted(t_ns, stamp))
        k1 = int(np.searchsorted(t_ns, stamp + int(horizon_s * 1e9)))
        if k1 >= len(truth) or k0 >= len(truth):
            break
        now = {t["id"]: t for t in truth[k0]["targets"] if t.get("active", True)}
        later = {t["id"]: t for t in truth[k1]["targets"]}
        for d in msg.get("targets", []):
            if not d.get("active", True) or not now:
                continue
            tid, gap = min(((i, np.hypot(t["x_um"] - d["x_um"], t["y_um"] - d["y_um"])) for i, t in now.items()),
                           key=lambda p: p[1])
            if gap > match_um or tid not in later or not later[tid].get("active", True):
                continue
            traj = trajectory(arena, d["x_um"], d["y_um"], d.get("vx_um_s", 0.0), d.get("vy_um_s", 0.0),
                              d["radius_um"], horizon_s)
            (px, py), = traj.at(horizon_s)
            errs.append(float(np.hypot(px - later[tid]["x_um"], py - later[tid]["y_um"])))
    return np.array(errs)


def prediction_metrics(rec: Any, metrics: dict[str, float | None]) -> Iterable[tuple[str, str, float | None, str]]:
    """Median and 95th percentile of the detected targets' prediction error over 5 s and 20 s (a
    ``register_metrics`` function)."""
    import json

    from swarmbus.config.world_source import resolve_world

    targets = [m.data for m in rec.messages if m.topic == "targets"]
    truth = [m.data for m in rec.messages if m.topic == "truth"]
    if not targets or not truth:
        raise LookupError("needs topics 'targets' and 'truth' (a simulated run with a detector)")
    meta = rec.metadata.get("profile", {})
    profile = json.loads(meta.get("resolved", "{}"))
    if "world" not in profile:
        raise LookupError("the recording's profile has no [world], so bounces cannot be predicted")
    arena = Arena(resolve_world(profile["world"], Path(meta.get("path", ".")).parent))
    for h in (5.0, 20.0):
        e = prediction_errors(arena, targets, truth, h)
        yield (f"prediction_error_{h:g}s_p50_um", f"target prediction error over {h:g} s, median",
               float(np.median(e)) if len(e) else None, "um")
        yield (f"prediction_error_{h:g}s_p95_um", f"target prediction error over {h:g} s, 95th percentile",
               float(np.percentile(e, 95)) if len(e) else None, "um")


def selection_metrics(rec: Any, metrics: dict[str, float | None]) -> Iterable[tuple[str, str, float | None, str]]:
    """The wall time of each selection decision (``path.select_time_s``), where the selector reports it."""
    times = np.array([m.data.get("select_time_s", 0.0) for m in rec.messages if m.topic == "path"])
    times = times[times > 0]
    if not len(times):
        raise LookupError("the selector reports no decision time (select_time_s), as shortest_path does not")
    yield ("select_time_median_s", "selection time per cycle, median (wall)", float(np.median(times)), "s")
    yield ("select_time_p95_s", "selection time per cycle, 95th percentile", float(np.percentile(times, 95)), "s")
    yield ("select_time_max_s", "selection time per cycle, maximum", float(times.max()), "s")
