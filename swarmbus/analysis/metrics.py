"""Metrics of a run, computed from its recorded messages alone.

Each group of metrics names the topics it needs; a recording without one of them gets a problem that names
the missing topic, and every other group is still computed. Definitions:

- **distance error**: at every position sample of the swarm (``truth`` where recorded, the detected ``swarm``
  otherwise, lost detections skipped), the distance to the polyline of the latest ``path`` stamped at or
  before it; samples before the first path or while no path is selected (``target_id`` -1 or no points) are
  left out. Mean, RMS, median, 95th percentile and maximum. The same from the detections alone
  (``error_detected_*``, as the paper measures) wherever ``swarm`` is recorded.
- **reference-point error** (``ref_error_*``, docs/twin.md section 7): the distance from the swarm to a
  desired point M_d moving along the selected path, from truth and from detections. M_d is the one the
  controller recorded on ``command`` when it used the reference-point reading; otherwise (or when a reference
  speed is asked for) one computed here by :class:`swarmbus.contract.reference.ReferenceTrack`, driven by the
  detections, at the stated speed (default: the run's pace, the swarm's mean progress along the paths), labelled so.
- **trajectory length**: the summed segment lengths of the same position samples.
- **planned paths**: every successful path of ``candidates`` (count, mean, first) and of ``path``.
- **eta**: l_B / l_A over plans made for the same situation (:func:`eta_pairs`): the same stamp and target,
  and the swarm and target positions the planners saw agree within a tolerance. Planners are told apart by
  what the recording says (each planned path's ``planner``, else the ``candidates`` message's source), never
  by builtin names; the caller names the baseline A. Within one recording (``eta_baseline`` given), plans
  by every other planner against the baseline's at one stamp; across two recordings (two profiles run with
  one seed, or a run and its replay), plans at the same stamp from matching inputs.
- **targets**: the time each target turned inactive in ``truth`` (``targets`` when no truth was recorded),
  and the time until all were.
- **collisions**: the last ``truth.collisions`` (wall contacts so far).
- **planner**: achieved rate (candidates messages per second of the run's clock) and the planning time per
  path (``plan_time_s``, wall seconds).
- **speed**: |displacement| over a sliding window of ``speed_window_s``, so position noise does not swamp it.
- **latency**: for every ``command``, the time since the freshest ``frame`` it descends from through the
  messages' ``parents`` ids, per hop and end to end; from ``wall_ns`` (wall-clock runs) or, where that is 0,
  from the recorder's receipt times (labelled so).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmbus.analysis.lineage import Lineage, Traced, receipt_clock
from swarmbus.analysis.planning_cycles import full_tree_share
from swarmbus.contract.geometry import point_polyline_distance, polyline_length
from swarmbus.contract.reference import progress_speed, reference_points
from swarmbus.record.mcap_file import Recording, read_recording

#: Topics any metric reads; reading only these keeps reports of long runs fast.
METRIC_TOPICS = {"truth", "swarm", "targets", "candidates", "path", "command", "frame"}


@dataclass
class Metric:
    """One reported figure: a key for CSV files, a label for tables, its value (None when unavailable)."""

    key: str
    label: str
    value: float | None
    unit: str = ""
    group: str = ""


@dataclass
class RunMetrics:
    """Every metric of one recording, the problems that prevented some, and time series for figures."""

    metrics: dict[str, Metric] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    series: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    plans: list[dict[str, Any]] = field(default_factory=list)
    truncated: bool = False
    #: Where the distance error's positions came from: "truth", "swarm" (detections), or "" (not computed).
    position_source: str = ""

    def add(self, key: str, label: str, value: float | None, unit: str = "", group: str = "") -> None:
        self.metrics[key] = Metric(key, label, None if value is None else float(value), unit, group)

    def flat(self) -> dict[str, float | None]:
        """Metric key to value, for CSV rows and statistics."""
        return {k: m.value for k, m in self.metrics.items()}


class MissingTopic(Exception):
    """A metric group needs a topic the recording does not hold."""


# --- pure functions of samples ----------------------------------------------------------------------------
def windowed_speed(t_s: np.ndarray, xy: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Speed at the centre of each window: |xy(t) - xy(t - window)| / window, for t from the first t + window."""
    t_s = np.asarray(t_s, dtype=float)
    if len(t_s) < 2:
        return np.empty(0), np.empty(0)
    j = np.searchsorted(t_s, t_s - window_s + 1e-9)
    ok = (t_s - t_s[j] > 0) & (t_s - t_s[0] >= window_s - 1e-9)
    i, j = np.nonzero(ok)[0], j[ok]
    dt = t_s[i] - t_s[j]
    speed = np.hypot(*(xy[i] - xy[j]).T) / dt
    return (t_s[i] + t_s[j]) / 2, speed


def sample_stats(values: np.ndarray) -> dict[str, float]:
    """Mean, RMS, median (p50), 95th percentile and maximum of a sample, by those keys."""
    v = np.asarray(values, dtype=float)
    return {"mean": float(v.mean()), "rms": float(np.sqrt((v ** 2).mean())), "p50": float(np.median(v)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max())}


# --- reading the recording into arrays -------------------------------------------------------------------
@dataclass
class _View:
    rec: Recording
    by_topic: dict[str, list[dict[str, Any]]]

    def need(self, topic: str, why: str) -> list[dict[str, Any]]:
        msgs = self.by_topic.get(topic, [])
        if not msgs:
            raise MissingTopic(f"{why}: needs topic '{topic}', which the recording does not contain")
        return msgs

    def positions(self, why: str) -> tuple[np.ndarray, np.ndarray, str]:
        """Times (s) and positions (um) of the swarm: truth where recorded, else the detected swarm."""
        truth = self.by_topic.get("truth", [])
        if truth:
            return (*_by_time([(m["stamp_ns"], m["swarm"]["x_um"], m["swarm"]["y_um"]) for m in truth]), "truth")
        if not self.by_topic.get("swarm"):
            raise MissingTopic(f"{why}: needs topic 'truth' or 'swarm', which the recording does not contain")
        return (*_by_time(self._detected()), "swarm")

    def detections(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Times (s) and positions (um) of the detected swarm (lost ones skipped), or None when not recorded."""
        rows = self._detected()
        return _by_time(rows) if rows else None

    def _detected(self) -> list[tuple[int, float, float]]:
        return [(m["stamp_ns"], m["x_um"], m["y_um"]) for m in self.by_topic.get("swarm", []) if not m.get("lost")]


def _by_time(rows: list[tuple[int, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """(stamp_ns, x, y) rows as times (s) and positions (um), in time order."""
    arr = np.array(rows, dtype=float).reshape(-1, 3)
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    return arr[:, 0] / 1e9, arr[:, 1:]


def _view(rec: Recording) -> _View:
    by_topic: dict[str, list[dict[str, Any]]] = {}
    for m in rec.messages:
        by_topic.setdefault(m.topic, []).append(m.data)
    for msgs in by_topic.values():
        msgs.sort(key=lambda d: d.get("stamp_ns", 0))
    return _View(rec, by_topic)


# --- metric groups ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReferenceOptions:
    """How the report places the reference point M_d (docs/twin.md section 7).

    ``speed_um_s`` None: the controller's recorded M_d where it used the reference-point reading, else an
    analysis M_d at the run's pace (the swarm's mean progress along the selected paths, from detections); a
    number: an analysis M_d at that speed, even where one was
    recorded. ``max_lag_um``: the analysis M_d waits while it leads the swarm by this much (0: never), as the
    controllers' ``reference_max_lag_um`` (default 100 um).
    """

    speed_um_s: float | None = None
    max_lag_um: float = 100.0


def _selected_paths(paths: list[dict[str, Any]]) -> tuple[np.ndarray, list[np.ndarray | None]]:
    """Stamps (s) of the ``path`` messages and each one's points (None where no path is selected)."""
    stamps = np.array([p["stamp_ns"] for p in paths], dtype=float) / 1e9
    pts = [None if p.get("target_id", 0) == -1 or not p.get("points_um") else
           np.asarray(p["points_um"], dtype=float).reshape(-1, 2) for p in paths]
    return stamps, pts


def _at(t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """Index of the latest sample of ``t_from`` at or before each time of ``t_to`` (-1: none yet)."""
    return np.searchsorted(t_from, t_to + 1e-9, side="right") - 1


def cross_track_errors(t: np.ndarray, xy: np.ndarray, path_t: np.ndarray,
                       paths: list[np.ndarray | None]) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each sample to the latest selected path (NaN where none) and that path's index (-1: none)."""
    idx = np.searchsorted(path_t, t, side="right") - 1
    err = np.full(len(t), np.nan)
    for k in np.unique(idx[idx >= 0]):
        if paths[k] is None:
            continue
        sel = idx == k
        err[sel] = point_polyline_distance(xy[sel], paths[k])
    return err, idx


def _add_stats(out: RunMetrics, prefix: str, what: str, note: str, values: np.ndarray, rows: tuple[str, ...]) -> None:
    """Rows ``{prefix}_{stat}_um`` of a sample; the first row's label carries ``note`` (source, reference)."""
    s = sample_stats(values)
    names = {"mean": "mean", "rms": "RMS", "p50": "median", "p95": "95th percentile", "max": "maximum"}
    for i, stat in enumerate(rows):
        label = f"{what}, {names[stat]}" + (f" ({note})" if i == 0 and note else "")
        out.add(f"{prefix}_{stat}_um", label, s[stat], "um", "path following")


@dataclass(frozen=True)
class _Samples:
    """Swarm positions of one source with their distance to the latest selected path and that path's index."""

    t_s: np.ndarray
    xy_um: np.ndarray
    cross_um: np.ndarray
    path_index: np.ndarray


def _following(v: _View, out: RunMetrics, reference: ReferenceOptions = ReferenceOptions()) -> None:
    why = "distance error"
    path_t, paths = _selected_paths(v.need("path", why))
    t, xy, source = v.positions(why)
    err, idx = cross_track_errors(t, xy, path_t, paths)
    ok = ~np.isnan(err)
    if not ok.any():
        raise MissingTopic(f"{why}: no '{source}' sample falls while a 'path' was selected")
    _add_stats(out, "error", "distance error", source, err[ok], ("mean", "rms", "p50", "p95", "max"))
    out.series["error_um"] = (t[ok], err[ok])
    out.position_source = source
    samples = {source: _Samples(t, xy, err, idx)}
    det = v.detections() if source != "swarm" else (t, xy)
    if det is not None:
        if source != "swarm":
            samples["swarm"] = _Samples(*det, *cross_track_errors(*det, path_t, paths))
        d = samples["swarm"]
        d_ok = ~np.isnan(d.cross_um)
        if d_ok.any():
            _add_stats(out, "error_detected", "distance error from detections", "", d.cross_um[d_ok],
                       ("mean", "p95", "max"))
            out.series["error_detected_um"] = (d.t_s[d_ok], d.cross_um[d_ok])
    _reference_following(v, out, samples, source, paths, reference)


def _recorded_reference(v: _View) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Stamps (s), M_d (NaN where a command has none) and lag of the controller's commands, or None."""
    commands = v.by_topic.get("command", [])
    if not any("ref_x_um" in c for c in commands):
        return None
    t = np.array([c["stamp_ns"] for c in commands], dtype=float) / 1e9
    md = np.array([(c.get("ref_x_um", np.nan), c.get("ref_y_um", np.nan)) for c in commands], dtype=float)
    lag = np.array([c.get("e_along_um", np.nan) for c in commands], dtype=float)
    return t, md.reshape(-1, 2), lag


def _reference_following(v: _View, out: RunMetrics, samples: dict[str, _Samples], primary: str,
                         paths: list[np.ndarray | None], reference: ReferenceOptions) -> None:
    """The reference-point error rows: M_d recorded by the controller, or placed here at a stated speed."""
    recorded = _recorded_reference(v) if reference.speed_um_s is None else None
    g = "path following"
    if recorded is not None:
        md_t, md, lag = recorded
        how = "recorded M_d"
        out.add("ref_recorded", "reference point M_d recorded by the controller (1) or placed by the report (0)",
                1, "", g)
    else:
        drive = samples.get("swarm", samples[primary])  # the controller's view where recorded
        drive_t, drive_xy, idx = drive.t_s, drive.xy_um, drive.path_index
        speed = reference.speed_um_s
        if speed is None:
            _, _, s_swarm = reference_points(drive_t, drive_xy, idx, paths, 0.0, 0.0)
            speed = progress_speed(drive_t, s_swarm, idx, paths)
        md, lag, _ = reference_points(drive_t, drive_xy, idx, paths, speed, reference.max_lag_um)
        md_t = drive_t
        how = "report's M_d at the run's pace" if reference.speed_um_s is None else f"report's M_d at {speed:g} um/s"
        out.add("ref_recorded", "reference point M_d recorded by the controller (1) or placed by the report (0)",
                0, "", g)
        out.add("ref_speed_um_s", "speed of the report's M_d along the path"
                + (" (the run's pace: mean progress along the paths)" if reference.speed_um_s is None else ""),
                speed, "um/s", g)
    for name in ([primary] + (["swarm"] if primary != "swarm" and "swarm" in samples else [])):
        t, xy, cross = samples[name].t_s, samples[name].xy_um, samples[name].cross_um
        j = _at(md_t, t)
        at = np.where(j[:, None] >= 0, md[np.maximum(j, 0)], np.nan)
        err = np.hypot(*(xy - at).T)
        ok = ~np.isnan(err) & ~np.isnan(cross)  # only while a path is selected, as the distance error
        if not ok.any():
            continue
        if name == primary:
            _add_stats(out, "ref_error", "reference-point error", f"{name}; {how}", err[ok],
                       ("mean", "rms", "p95", "max"))
            out.series["ref_error_um"] = (t[ok], err[ok])
        else:
            _add_stats(out, "ref_error_detected", "reference-point error from detections", how, err[ok],
                       ("mean", "p95", "max"))
            out.series["ref_error_detected_um"] = (t[ok], err[ok])
    lag_ok = ~np.isnan(lag)
    if lag_ok.any():
        out.add("ref_lag_mean_um", "along-track lag behind M_d, mean (negative: ahead)", float(lag[lag_ok].mean()),
                "um", g)
        out.add("ref_lag_max_um", "along-track lag behind M_d, maximum", float(lag[lag_ok].max()), "um", g)


def _trajectory(v: _View, out: RunMetrics, speed_window_s: float) -> None:
    t, xy, source = v.positions("trajectory length")
    g = "motion"
    out.add("trajectory_length_um", f"executed trajectory length ({source})", polyline_length(xy), "um", g)
    out.series["trajectory_um"] = (t, xy)
    ts, speed = windowed_speed(t, xy, speed_window_s)
    if len(speed):
        out.add("speed_mean_um_s", f"swarm speed, mean ({speed_window_s:g} s window)", float(speed.mean()), "um/s", g)
        out.add("speed_max_um_s", "swarm speed, maximum", float(speed.max()), "um/s", g)
        out.series["speed_um_s"] = (ts, speed)
    out.add("duration_s", "recorded duration", float(t[-1] - t[0]) if len(t) else 0.0, "s", g)


def _plans(v: _View, out: RunMetrics) -> None:
    cands = v.need("candidates", "planned path lengths")
    for c in cands:
        for p in c.get("paths", []):
            length = p.get("length_um") or polyline_length(np.asarray(p.get("points_um", []), dtype=float))
            out.plans.append({"t_s": c["stamp_ns"] / 1e9, "planner": _planner_of(p, c),
                              "target_id": p["target_id"], "length_um": float(length),
                              "plan_time_s": float(p.get("plan_time_s", 0.0)), "success": bool(p.get("success", True)),
                              "tree_size": int(p.get("tree_size", 0)),
                              "min_clearance_um": float(p.get("min_clearance_um", 0.0))})
    g = "planning"
    ok = [p for p in out.plans if p["success"]]
    out.add("plans", "planned paths (candidates)", len(out.plans), "", g)
    out.add("plan_success", "planning success rate", len(ok) / len(out.plans) if out.plans else None, "", g)
    if ok:
        lengths = np.array([p["length_um"] for p in ok])
        out.add("planned_length_mean_um", "planned path length, mean", float(lengths.mean()), "um", g)
        out.add("planned_length_first_um", "planned path length, first plan (shortest)",
                float(min(p["length_um"] for p in ok if p["t_s"] == ok[0]["t_s"])), "um", g)
    times = np.array([p["plan_time_s"] for p in out.plans]) if out.plans else np.empty(0)
    if len(times):
        out.add("plan_time_mean_s", "planning time per path, mean", float(times.mean()), "s", g)
        out.add("plan_time_p95_s", "planning time per path, 95th percentile", float(np.percentile(times, 95)), "s", g)
        out.add("plan_time_max_s", "planning time per path, maximum", float(times.max()), "s", g)
    stamps = np.array([c["stamp_ns"] for c in cands], dtype=float) / 1e9
    span = stamps[-1] - stamps[0]
    out.add("planner_rate_hz", "planner achieved rate", (len(stamps) - 1) / span if span > 0 else None, "Hz", g)


def _selected(v: _View, out: RunMetrics) -> None:
    paths = [p for p in v.need("path", "selected path lengths") if p.get("target_id", 0) != -1 and p.get("points_um")]
    lengths = np.array([p.get("length_um") or polyline_length(np.asarray(p["points_um"])) for p in paths])
    g = "planning"
    out.add("selected_length_mean_um", "selected path length, mean", float(lengths.mean()) if len(lengths) else None,
            "um", g)
    out.add("target_switches", "changes of the immediate target",
            sum(1 for a, b in zip(paths, paths[1:], strict=False) if a["target_id"] != b["target_id"]), "", g)


def _targets(v: _View, out: RunMetrics) -> None:
    msgs = v.by_topic.get("truth") or v.by_topic.get("targets")
    if not msgs:
        raise MissingTopic("target tracking times: needs topic 'truth' (or 'targets'), which the recording "
                           "does not contain")
    key = "targets"
    t0 = msgs[0]["stamp_ns"]
    seen: set[int] = set()
    tracked: dict[int, float] = {}
    for m in msgs:
        for tg in m.get(key, []):
            seen.add(tg["id"])
            if not tg.get("active", True) and tg["id"] not in tracked:
                tracked[tg["id"]] = (m["stamp_ns"] - t0) / 1e9
    g = "targets"
    out.add("targets", "targets", len(seen), "", g)
    out.add("targets_tracked", "targets tracked", len(tracked), "", g)
    for tid in sorted(seen):
        out.add(f"target_{tid}_tracked_s", f"target {tid} tracked at", tracked.get(tid), "s", g)
    all_done = max(tracked.values()) if seen and len(tracked) == len(seen) else None
    out.add("all_tracked_s", "time until all targets were tracked", all_done, "s", g)


def _collisions(v: _View, out: RunMetrics) -> None:
    truth = v.need("truth", "wall collisions")
    out.add("collisions", "wall collisions", max(int(m.get("collisions", 0)) for m in truth), "", "safety")


def _latency(v: _View, out: RunMetrics) -> None:
    commands = v.need("command", "camera-to-command latency")
    if not (v.by_topic.get("frame") or v.by_topic.get("truth")):
        v.need("frame", "camera-to-command latency")
    lineage = Lineage(v.rec)
    use_wall = any(d.get("wall_ns") for d in commands)
    clock: Callable[[Traced], int] = (lambda m: m.wall_ns) if use_wall else receipt_clock
    clock_name = "wall_ns" if use_wall else "recorder receipt times"
    ends: list[float] = []
    hops: dict[str, list[float]] = {}
    # The camera's frames where the detector worked on them, else the simulator's truth (truth detector).
    for origin in ("frame", "truth"):
        freshest = lineage.freshest(origin, clock, max_depth=32)
        chains = [freshest(f"{c.get('source')}/{c.get('seq', 0)}") for c in commands]
        chains = [c for c in chains if c is not None]
        if chains:
            break
    for chain in chains:
        msgs = chain.messages[::-1]  # from the command back to the origin
        for child, parent in zip(msgs, msgs[1:], strict=False):
            hops.setdefault(f"{parent.topic}->{child.topic}", []).append((clock(child) - clock(parent)) / 1e9)
        ends.append((clock(msgs[0]) - clock(msgs[-1])) / 1e9)
    if not ends:
        raise MissingTopic("camera-to-command latency: no 'command' descends from a recorded 'frame' (or "
                           "'truth') through its parents")
    g = "latency"
    arr = np.array(ends)
    out.add("latency_mean_s", f"{origin}-to-command latency, mean ({clock_name})", float(arr.mean()), "s", g)
    out.add("latency_p95_s", f"{origin}-to-command latency, 95th percentile", float(np.percentile(arr, 95)), "s", g)
    out.add("latency_max_s", f"{origin}-to-command latency, maximum", float(arr.max()), "s", g)
    for hop, vals in sorted(hops.items()):
        out.add(f"latency_{hop.replace('->', '_to_')}_s", f"latency {hop}, mean", float(np.mean(vals)), "s", g)


# --- eta: the same situation planned twice ---------------------------------------------------------------
@dataclass(frozen=True)
class PlanPair:
    """Two plans for one situation: stamp, target, and the lengths l_a and l_b."""

    t_s: float
    target_id: int
    length_a_um: float
    length_b_um: float

    @property
    def ratio(self) -> float:
        return self.length_b_um / self.length_a_um


def _planner_of(path: dict[str, Any], candidates: dict[str, Any]) -> str:
    """Who planned a path, as the recording says: its ``planner`` field, else the planning node."""
    return path.get("planner") or candidates.get("source", "")


def _plans_by_key(rec: Recording, planner: str | None = None) -> dict[tuple[int, int], float]:
    out: dict[tuple[int, int], float] = {}
    for m in rec.messages:
        if m.topic != "candidates":
            continue
        for p in m.data.get("paths", []):
            if p.get("success", True) and (planner is None or _planner_of(p, m.data) == planner) \
                    and p.get("length_um", 0) > 0:
                out[(m.stamp_ns, int(p["target_id"]))] = float(p["length_um"])
    return out


def _inputs_at(rec: Recording) -> dict[int, tuple[np.ndarray, dict[int, np.ndarray]]]:
    """What a planner saw at each stamp: the latest detected swarm position and target positions."""
    swarm: list[tuple[int, np.ndarray]] = []
    targets: list[tuple[int, dict[int, np.ndarray]]] = []
    for m in rec.messages:
        if m.topic == "swarm":
            swarm.append((m.stamp_ns, np.array([m.data["x_um"], m.data["y_um"]])))
        elif m.topic == "targets":
            targets.append((m.stamp_ns, {t["id"]: np.array([t["x_um"], t["y_um"]]) for t in m.data["targets"]}))
    swarm.sort(key=lambda s: s[0])
    targets.sort(key=lambda s: s[0])
    out = {}
    s_t = [s[0] for s in swarm]
    g_t = [g[0] for g in targets]
    for m in rec.messages:
        if m.topic == "candidates":
            i = int(np.searchsorted(s_t, m.stamp_ns, side="right")) - 1
            j = int(np.searchsorted(g_t, m.stamp_ns, side="right")) - 1
            if i >= 0:
                out[m.stamp_ns] = (swarm[i][1], targets[j][1] if j >= 0 else {})
    return out


def eta_pairs(a: Recording, b: Recording | None = None, *, planner_a: str | None = None,
              planner_b: str | None = None, tol_um: float = 1.0) -> list[PlanPair]:
    """Plans made for the same situation by A and B; eta = l_B / l_A is :attr:`PlanPair.ratio`.

    With one recording, plans by ``planner_a`` and ``planner_b`` (both required: names as recorded in each
    planned path's ``planner``) with the same stamp and target, the same inputs by construction. With two,
    every successful plan of ``a`` and of ``b`` (of ``planner_a`` / ``planner_b`` only, where given) with the
    same stamp and target whose swarm and target positions (latest ``swarm`` and ``targets`` at the stamp)
    agree within ``tol_um``: the first plans of two profiles run with one seed, or every plan of a run and
    its replay.
    """
    if b is None:
        if planner_a is None or planner_b is None:
            raise ValueError("eta_pairs within one recording needs planner_a and planner_b")
        la, lb = _plans_by_key(a, planner_a), _plans_by_key(a, planner_b)
        keys = sorted(la.keys() & lb.keys())
    else:
        la, lb = _plans_by_key(a, planner_a), _plans_by_key(b, planner_b)
        ia, ib = _inputs_at(a), _inputs_at(b)
        keys = []
        for key in sorted(la.keys() & lb.keys()):
            stamp, tid = key
            if stamp not in ia or stamp not in ib:
                continue
            (sa, ga), (sb, gb) = ia[stamp], ib[stamp]
            if np.hypot(*(sa - sb)) > tol_um or tid not in ga or tid not in gb or np.hypot(*(ga[tid] - gb[tid])) > tol_um:
                continue
            keys.append(key)
    return [PlanPair(k[0] / 1e9, k[1], la[k], lb[k]) for k in keys]


def _eta_within(rec: Recording, out: RunMetrics, baseline: str | None) -> None:
    """eta of every other planner of the recording against ``baseline`` (none without a baseline)."""
    names = {p["planner"] for p in out.plans}
    if baseline is None or baseline not in names:
        return
    others = sorted(names - {baseline})
    for other in others:
        pairs = eta_pairs(rec, planner_a=baseline, planner_b=other)
        if not pairs:
            continue
        r = np.array([p.ratio for p in pairs])
        key = "eta" if len(others) == 1 else f"eta_{other}"
        g = "planning"
        out.add(f"{key}_median", f"eta = l_{other}/l_{baseline}, median (same situations)", float(np.median(r)), "", g)
        out.add(f"{key}_min", f"eta {other}, minimum", float(r.min()), "", g)
        out.add(f"{key}_max", f"eta {other}, maximum", float(r.max()), "", g)


# --- entry points ----------------------------------------------------------------------------------------
def compute_metrics(rec: Recording, speed_window_s: float = 1.0, eta_baseline: str | None = None,
                    reference: ReferenceOptions = ReferenceOptions()) -> RunMetrics:
    """Every metric that the recording's topics allow; the others are listed in ``problems``.

    ``eta_baseline`` names the planner (as recorded) that the recording's other planners are measured
    against; without it a recording with several planners reports no eta. ``reference`` places the reference
    point of the reference-point error.
    """
    v = _view(rec)
    out = RunMetrics(truncated=rec.truncated)
    if rec.truncated:
        out.problems.append(f"{rec.path}: the recording is truncated; metrics cover the {len(rec.messages)} "
                            f"messages before the cut")
    groups: Iterable[Callable[[], None]] = (
        lambda: _following(v, out, reference), lambda: _trajectory(v, out, speed_window_s), lambda: _plans(v, out),
        lambda: full_tree_share(v.need("candidates", "the share of full plans"), out.add),
        lambda: _eta_within(rec, out, eta_baseline), lambda: _selected(v, out), lambda: _targets(v, out),
        lambda: _collisions(v, out), lambda: _latency(v, out))
    for group in groups:
        try:
            group()
        except MissingTopic as exc:
            out.problems.append(str(exc))
    _plugin_metrics(rec, out)
    return out


def _plugin_metrics(rec: Recording, out: RunMetrics) -> None:
    """The metrics plugins add through the ``register_metrics`` hook (a failing one becomes a problem)."""
    from swarmbus.config.registry import registry

    for group, fn in registry().metrics:
        try:
            for key, label, value, unit in fn(rec, out.flat()):
                out.add(key, label, value, unit, group)
        except LookupError as exc:
            out.problems.append(f"{group}: {exc}")


def metrics_of(path: str, speed_window_s: float = 1.0, eta_baseline: str | None = None,
               reference: ReferenceOptions = ReferenceOptions()) -> tuple[Recording, RunMetrics]:
    """Read a recording (only the topics metrics use) and compute its metrics."""
    rec = read_recording(path, topics=METRIC_TOPICS)
    return rec, compute_metrics(rec, speed_window_s, eta_baseline, reference)
