"""Figures of runs and studies as PNG files (matplotlib, Agg backend): the paper's Figs. 5-8 and study plots.

The world of a run is read from its recording: the resolved profile's ``world`` table, resolved relative to
the profile's folder, so a recording draws its own maze.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402

from swarmbus.analysis.metrics import RunMetrics  # noqa: E402
from swarmbus.record.mcap_file import Recording  # noqa: E402

TARGET_COLOURS = ("tab:green", "tab:purple", "tab:orange", "tab:blue", "tab:brown", "tab:pink", "tab:olive")


def world_of(rec: Recording) -> Any:
    """The recording's world, or None when the metadata names none or it cannot be resolved here."""
    from swarmbus.config.world_source import resolve_world
    from swarmbus.contract.errors import SwarmbusError

    meta = rec.metadata.get("profile", {})
    try:
        spec = json.loads(meta.get("resolved", "{}")).get("world")
    except json.JSONDecodeError:
        return None
    if not spec:
        return None
    try:
        return resolve_world(spec, Path(meta.get("path", ".")).parent)
    except SwarmbusError:
        return None


def _draw_world(ax: Any, world: Any) -> None:
    ax.add_patch(Rectangle((0, 0), world.width_um, world.height_um, fill=False, lw=1.5, ec="black"))
    for poly in world.walls:
        ax.add_patch(Polygon(np.asarray(poly), closed=True, fc="0.35", ec="0.2", lw=0.5))
    ax.set_xlim(0, world.width_um)
    ax.set_ylim(0, world.height_um)


def trajectory_figure(rec: Recording, metrics: RunMetrics, path: str | Path, title: str = "") -> Path:
    """The swarm's trajectory over the maze with the planned and selected paths and the targets (Figs. 5, 8a)."""
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    world = world_of(rec)
    if world is not None:
        _draw_world(ax, world)
    for m in rec.messages:
        if m.topic == "candidates":
            for p in m.data.get("paths", []):
                pts = np.asarray(p.get("points_um", []), dtype=float).reshape(-1, 2)
                if len(pts) > 1:
                    ax.plot(pts[:, 0], pts[:, 1], color="0.6", lw=0.4, alpha=0.35, zorder=1)
    last_path: dict[int, np.ndarray] = {}
    for m in rec.messages:
        if m.topic == "path" and m.data.get("target_id", -1) != -1:
            pts = np.asarray(m.data.get("points_um", []), dtype=float).reshape(-1, 2)
            if len(pts) > 1:
                tid = int(m.data["target_id"])
                colour = TARGET_COLOURS[tid % len(TARGET_COLOURS)]
                ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=0.6, alpha=0.5, zorder=2)
                last_path.setdefault(tid, pts)
    _draw_targets(ax, rec)
    if "trajectory_um" in metrics.series:
        _, xy = metrics.series["trajectory_um"]
        ax.plot(xy[:, 0], xy[:, 1], color="tab:red", lw=1.6, label="swarm", zorder=4)
        ax.plot(*xy[0], "o", color="tab:red", ms=6, zorder=5)
        ax.plot(*xy[-1], "s", color="tab:red", ms=6, zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    ax.set_title(title or "trajectory and planned paths")
    ax.plot([], [], color="0.6", lw=0.6, label="planned paths (candidates)")
    ax.plot([], [], color=TARGET_COLOURS[0], lw=0.8, label="selected paths (by target)")
    ax.plot([], [], ":", color="0.3", lw=1.0, label="targets")
    ax.legend(loc="upper right", fontsize=7)
    return _save(fig, path)


def _draw_targets(ax: Any, rec: Recording) -> None:
    truth = [m for m in rec.messages if m.topic == "truth"] or [m for m in rec.messages if m.topic == "targets"]
    tracks: dict[int, list[tuple[float, float]]] = {}
    last: dict[int, dict[str, Any]] = {}
    for m in truth:
        for tg in m.data.get("targets", []):
            tracks.setdefault(tg["id"], []).append((tg["x_um"], tg["y_um"]))
            last[tg["id"]] = tg
    for tid, pts in tracks.items():
        arr = np.asarray(pts)
        colour = TARGET_COLOURS[tid % len(TARGET_COLOURS)]
        ax.plot(arr[:, 0], arr[:, 1], ls=":", color=colour, lw=1.0, zorder=3)
        tg = last[tid]
        ax.add_patch(Circle((tg["x_um"], tg["y_um"]), tg["radius_um"], fill=False, lw=1.5, zorder=3,
                            ec="0.5" if not tg.get("active", True) else colour))
        ax.annotate(f"T{tid}", (tg["x_um"], tg["y_um"]), ha="center", va="center", fontsize=8, zorder=3)


def series_figure(metrics: Sequence[RunMetrics], key: str, path: str | Path, ylabel: str,
                  labels: Sequence[str] = (), title: str = "") -> Path | None:
    """A time series (``error_um`` for Figs. 7b/8c, ``speed_um_s`` for Fig. 8b) of one or more runs."""
    runs = [(m, labels[i] if i < len(labels) else "") for i, m in enumerate(metrics) if key in m.series]
    if not runs:
        return None
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    for m, label in runs:
        t, v = m.series[key]
        ax.plot(t, v, lw=0.9, label=label or None)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if any(label for _, label in runs):
        ax.legend(fontsize=8)
    return _save(fig, path)


#: The error series a run's error figure draws, with their legends (Figs. 7b, 8c and the second reading).
ERROR_SERIES = (("error_um", "cross-track distance ({source})", "tab:blue", "-"),
                ("error_detected_um", "cross-track distance (detections)", "tab:cyan", "-"),
                ("ref_error_um", "reference-point error ({source})", "tab:red", "-"),
                ("ref_error_detected_um", "reference-point error (detections)", "tab:orange", "-"))


def error_figure(metrics: RunMetrics, path: str | Path, title: str = "") -> Path | None:
    """A run's distance errors over time: cross-track and reference-point, from truth and from detections.

    Where truth is not recorded the main series are from detections, and the detection-only series (the same
    samples) are left out.
    """
    source = "truth" if metrics.position_source == "truth" else "detections"
    keys = [row for row in ERROR_SERIES if row[0] in metrics.series
            and not (source == "detections" and "detected" in row[0])]
    if not keys:
        return None
    panels = [[row for row in keys if not row[0].startswith("ref_")], [row for row in keys if row[0].startswith("ref_")]]
    panels = [p for p in panels if p]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 2.6 * len(panels) + 0.6), sharex=True, squeeze=False)
    for ax, rows in zip(axes[:, 0], panels, strict=True):
        for key, legend, colour, style in rows:
            t, v = metrics.series[key]
            ax.plot(t, v, style, color=colour, lw=0.8, alpha=0.85, label=legend.format(source=source))
        ax.set_ylabel("error (um)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("t (s)")
    axes[0, 0].set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def study_box_figure(values: dict[str, dict[str, list[float]]], labels: Sequence[str], path: str | Path,
                     units: dict[str, str] | None = None) -> Path | None:
    """One panel per metric: each profile's values over seeds as a box with the points on top."""
    keys = [k for k, per in values.items() if any(per.get(lab) for lab in labels)]
    if not keys:
        return None
    cols = min(3, len(keys))
    rows = (len(keys) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.0 * rows), squeeze=False)
    rng = np.random.default_rng(0)
    for ax, key in zip(axes.flat, keys, strict=False):
        data = [np.asarray(values[key].get(lab, []), dtype=float) for lab in labels]
        ax.boxplot([d if len(d) else [np.nan] for d in data], showfliers=False)
        ax.set_xticks(range(1, len(labels) + 1), labels=labels, rotation=20, fontsize=7)
        for i, d in enumerate(data, start=1):
            ax.plot(i + rng.uniform(-0.12, 0.12, len(d)), d, ".", color="tab:red", alpha=0.6, ms=4)
        unit = (units or {}).get(key, "")
        ax.set_title(f"{key}{f' ({unit})' if unit else ''}", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, path)


def sweep_figure(xs: Sequence[float], groups: dict[str, tuple[list[float], list[float], list[float]]],
                 param: str, metric: str, path: str | Path, unit: str = "") -> Path:
    """A metric's median (with its 95 % interval) against one varied parameter; one line per other setting."""
    fig, ax = plt.subplots(figsize=(5.0, 3.4))
    for name, (med, lo, hi) in groups.items():
        med_a, lo_a, hi_a = (np.asarray(v, dtype=float) for v in (med, lo, hi))
        yerr = np.vstack([np.abs(med_a - lo_a), np.abs(hi_a - med_a)])
        ax.errorbar(xs, med_a, yerr=np.nan_to_num(yerr), marker="o", capsize=3, lw=1, label=name or None)
    ax.set_xlabel(param)
    ax.set_ylabel(f"{metric}{f' ({unit})' if unit else ''}")
    ax.grid(alpha=0.3)
    if any(groups):
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
