"""Studies: profiles (or a grid of parameter values) run over seeds, compared with honest statistics.

Every run is a task: it runs one profile with one seed under the sim clock in its own host process (which
starts a process per node), computes the run's metrics and returns them with its recording. Locally the tasks
run ``jobs`` at a time; with ``cluster`` they are submitted to an existing Dask distributed scheduler through
its ``concurrent.futures`` executor, so both paths share this code. A run is keyed by a hash of its resolved
profile (seed and overrides included) and duration; a finished run leaves ``runs/KEY.json`` beside
``runs/KEY.mcap`` in the study folder and is reused, so an interrupted study resumes where it stopped.
Changing a world file or the code does not change the key: pass ``fresh`` to run everything again.

Statistics per metric and variant: the median over seeds with a 95 % bootstrap interval (percentile
method, 2000 resamples, fixed random state); each variant against the first (the baseline) with a Wilcoxon
signed-rank test over the seeds both have a value for (paired by seed), and the median paired difference.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from swarmbus.config.profile import deep_merge, load_profile
from swarmbus.contract.errors import SwarmbusError

#: Metrics shown in the terminal table of a sweep and plotted against each varied parameter.
HEADLINE = ("error_mean_um", "error_max_um", "trajectory_length_um", "planned_length_mean_um", "all_tracked_s",
            "targets_tracked", "collisions", "speed_mean_um_s", "planner_rate_hz", "plan_time_mean_s",
            "eta_vs_baseline")
#: Per-run metrics left out of the summary (kept in runs.csv): target ids differ from seed to seed.
PER_RUN_ONLY = re.compile(r"^target_\d+_tracked_s$")
#: Topics dropped from the kept recordings unless asked otherwise (camera frames dominate their size).
BULKY_TOPICS = ("frame",)


# --- what to run -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """One column of a study: a profile file and the overrides (a sweep's grid point) merged over it."""

    label: str
    profile: Path
    overrides: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)
    settings: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)


@dataclass
class RunSpec:
    """One task: a variant with a seed, its resolved profile and the key it is stored under."""

    variant: str
    seed: int
    duration_s: float
    path: str
    data: dict[str, Any]
    key: str
    settings: dict[str, Any] = field(default_factory=dict)

    def task(self) -> dict[str, Any]:
        return {"variant": self.variant, "seed": self.seed, "duration_s": self.duration_s, "path": self.path,
                "data": self.data, "key": self.key, "settings": self.settings}


def run_key(data: dict[str, Any], duration_s: float) -> str:
    """A stable hash of the resolved profile (private bookkeeping keys left out) and the duration."""
    public = {k: v for k, v in data.items() if not k.startswith("_")}
    text = json.dumps({"profile": public, "duration_s": duration_s}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def plan_runs(variants: Sequence[Variant], seeds: Sequence[int], duration_s: float | None) -> list[RunSpec]:
    """Every (variant, seed) task with its validated profile; errors name the profile file and key."""
    specs: list[RunSpec] = []
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise SwarmbusError(f"study: two variants share a label ({', '.join(labels)}); give profiles distinct "
                            f"file names.")
    for v in variants:
        for seed in seeds:
            prof = load_profile(v.profile, deep_merge(v.overrides, {"seed": int(seed)}))
            if prof.clock["mode"] != "sim":
                raise SwarmbusError(f"{v.profile}: key 'clock.mode' is {prof.clock['mode']!r}; a study runs under "
                                    f"the sim clock: set [clock] mode = \"sim\".")
            dur = duration_s if duration_s is not None else prof.clock.get("duration_s")
            if dur is None:
                raise SwarmbusError(f"{v.profile}: no duration: set [clock] duration_s in the profile or pass "
                                    f"--duration S.")
            specs.append(RunSpec(v.label, int(seed), float(dur), str(prof.path.resolve()), prof.data,
                                 run_key(prof.data, float(dur)), dict(v.settings)))
    return specs


# --- running one task ------------------------------------------------------------------------------------
def execute_run(task: dict[str, Any], record_dir: str | None = None, return_bytes: bool = False,
                drop_topics: Sequence[str] = BULKY_TOPICS) -> dict[str, Any]:
    """Run one task in a fresh host process and return its metrics (and its MCAP bytes when asked).

    With ``record_dir`` the recording stays there as ``KEY.mcap``; without, it goes to a temporary folder
    that is removed after its bytes are read (a cluster worker on another machine).
    """
    workdir = Path(record_dir) if record_dir else Path(tempfile.mkdtemp(prefix="swarmbus-run-"))
    workdir.mkdir(parents=True, exist_ok=True)
    record = workdir / f"{task['key']}.mcap"
    result_path = workdir / f"{task['key']}.result.json"
    try:
        job = {**task, "record": str(record), "result": str(result_path), "drop_topics": list(drop_topics)}
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.run([sys.executable, "-m", "swarmbus.study.runner"], input=json.dumps(job).encode(),
                              capture_output=True, env=env, timeout=max(600.0, 20.0 * task["duration_s"]))
        if not result_path.exists():
            tail = proc.stderr.decode(errors="replace").strip().splitlines()[-15:]
            return {**_identity(task), "exit_code": proc.returncode or 1, "reason": "\n".join(tail) or "no result",
                    "metrics": {}, "units": {}, "labels": {}, "problems": [], "wall_s": 0.0}
        out = json.loads(result_path.read_text())
        result_path.unlink()
        if return_bytes and record.exists():
            out["mcap"] = record.read_bytes()
        return out
    finally:
        if record_dir is None:
            shutil.rmtree(workdir, ignore_errors=True)


def _identity(task: dict[str, Any]) -> dict[str, Any]:
    return {k: task[k] for k in ("key", "variant", "seed", "duration_s", "settings")}


def _run_in_this_process(job: dict[str, Any]) -> None:
    """The body of the task's host process: run, compute metrics, strip bulky topics, write the result."""
    from rich.console import Console

    from swarmbus.analysis.metrics import metrics_of
    from swarmbus.config.profile import validate
    from swarmbus.runtime.bus import free_port
    from swarmbus.runtime.host import Host

    profile = validate(Path(job["path"]), job["data"])
    record = Path(job["record"])
    log = io.StringIO()
    t0 = time.monotonic()
    for attempt in range(3):
        try:
            res = Host(profile, duration_s=job["duration_s"], record=record, console=Console(file=log, width=120),
                       port=free_port(),
                       extra_metadata={"study_key": job["key"], "variant": job["variant"]}).run()
            break
        except SwarmbusError as exc:  # another run took the port between free_port() and binding it
            if "port" not in str(exc) or attempt == 2:
                raise
    wall = time.monotonic() - t0
    out = {**_identity(job), "exit_code": res.exit_code, "reason": res.reason, "wall_s": wall,
           "sim_s": res.sim_time_s, "metrics": {}, "units": {}, "labels": {}, "problems": []}
    if record.exists():
        _, m = metrics_of(str(record))
        out.update(metrics=m.flat(), units={k: v.unit for k, v in m.metrics.items()},
                   labels={k: v.label for k, v in m.metrics.items()}, problems=m.problems)
        if job.get("drop_topics"):
            strip_topics(record, set(job["drop_topics"]))
    if res.exit_code != 0:
        out["reason"] = f"{res.reason}\n{log.getvalue()[-2000:]}"
    Path(job["result"]).write_text(json.dumps(out))


def strip_topics(path: Path, drop: set[str]) -> None:
    """Rewrite a recording without the given topics (in place, through a temporary file)."""
    from swarmbus.record.mcap_file import recover

    tmp = path.with_suffix(".tmp.mcap")
    recover(path, tmp, drop_topics=drop)
    tmp.replace(path)


# --- running a study -------------------------------------------------------------------------------------
@dataclass
class StudyResult:
    """Every run's row (metrics included) in variant and seed order, and where they are stored."""

    variants: list[Variant]
    seeds: list[int]
    rows: list[dict[str, Any]]
    out: Path
    reused: int = 0
    wall_s: float = 0.0

    def values(self, key: str, variant: str) -> dict[int, float]:
        """Seed to value of one metric for one variant (runs without the value left out)."""
        return {r["seed"]: r["metrics"][key] for r in self.rows
                if r["variant"] == variant and r["metrics"].get(key) is not None}

    @property
    def metric_keys(self) -> list[str]:
        keys: dict[str, None] = {}
        for r in self.rows:
            keys.update(dict.fromkeys(r["metrics"]))
        return list(keys)

    def unit(self, key: str) -> str:
        return next((r["units"].get(key, "") for r in self.rows if key in r.get("units", {})), "")

    def label(self, key: str) -> str:
        return next((r["labels"][key] for r in self.rows if key in r.get("labels", {})), key)


def run_study(variants: Sequence[Variant], seeds: Sequence[int], out: str | Path, jobs: int = 2,
              duration_s: float | None = None, cluster: str | None = None, fresh: bool = False,
              keep_topics: bool = False, progress: Callable[[int, int, dict[str, Any] | None], None] | None = None
              ) -> StudyResult:
    """Run every variant over every seed (reusing finished runs) and return the rows; see the module doc."""
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    specs = plan_runs(variants, seeds, duration_s)
    t0 = time.monotonic()
    rows: dict[str, dict[str, Any]] = {}
    todo: list[RunSpec] = []
    for spec in specs:
        done = runs_dir / f"{spec.key}.json"
        if not fresh and done.exists() and (runs_dir / f"{spec.key}.mcap").exists():
            rows[spec.key] = json.loads(done.read_text())
        else:
            todo.append(spec)
    reused = len(rows)
    total = len(specs)
    if progress:
        progress(len(rows), total, None)
    drop = () if keep_topics else BULKY_TOPICS
    executor, client = _executor(jobs, cluster)
    try:
        # A worker of a cluster may live on another machine: it sends the recording back as bytes.
        remote = client is not None
        futures = {executor.submit(execute_run, s.task(), None if remote else str(runs_dir), remote, drop): s
                   for s in todo}
        for fut in cf.as_completed(futures):
            spec = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # a task that died outright (worker lost, timeout)
                row = {**_identity(spec.task()), "exit_code": 1, "reason": f"{type(exc).__name__}: {exc}",
                       "metrics": {}, "units": {}, "labels": {}, "problems": [], "wall_s": 0.0}
            data = row.pop("mcap", None)
            if data is not None:
                (runs_dir / f"{spec.key}.mcap").write_bytes(data)
            row["record"] = str(runs_dir / f"{spec.key}.mcap")
            if row.get("exit_code") == 0:
                (runs_dir / f"{spec.key}.json").write_text(json.dumps(row))
            rows[spec.key] = row
            if progress:
                progress(len(rows), total, row)
    finally:
        if client is None:
            executor.shutdown(wait=True, cancel_futures=True)
        else:
            executor.shutdown(wait=True)
        if client is not None:
            client.close()
    ordered = [rows[s.key] for s in specs]
    result = StudyResult(list(variants), [int(s) for s in seeds], ordered, out, reused, time.monotonic() - t0)
    add_eta_vs_baseline(result)
    return result


def _executor(jobs: int, cluster: str | None) -> tuple[cf.Executor, Any]:
    if cluster is None:
        # Each task waits on its own host process, so threads suffice to keep ``jobs`` runs going.
        return cf.ThreadPoolExecutor(max_workers=max(1, jobs)), None
    try:
        from distributed import Client
    except ImportError:
        raise SwarmbusError("--cluster needs dask.distributed: pip install 'swarmbus[cluster]'.") from None
    try:
        client = Client(cluster, timeout=10)
    except OSError as exc:
        raise SwarmbusError(f"--cluster {cluster}: cannot reach the Dask scheduler there ({exc}); give the "
                            f"scheduler's address, e.g. tcp://10.0.0.5:8786.") from None
    return client.get_executor(pure=False), client


def add_eta_vs_baseline(result: StudyResult) -> None:
    """For every variant but the first: l_variant / l_baseline over plans for matching situations, per seed."""
    from swarmbus.analysis.metrics import eta_pairs
    from swarmbus.record.mcap_file import read_recording

    if len(result.variants) < 2:
        return
    topics = {"candidates", "swarm", "targets"}
    base = result.variants[0].label
    by = {(r["variant"], r["seed"]): r for r in result.rows}
    cache: dict[str, Any] = {}

    def rec(row: dict[str, Any]) -> Any:
        path = row.get("record", "")
        if path not in cache:
            cache[path] = read_recording(path, topics=topics) if Path(path).exists() else None
        return cache[path]

    for v in result.variants[1:]:
        for seed in result.seeds:
            a, b = by.get((base, seed)), by.get((v.label, seed))
            if not a or not b or "plans" not in a["metrics"] or "plans" not in b["metrics"]:
                continue
            ra, rb = rec(a), rec(b)
            pairs = eta_pairs(ra, rb) if ra is not None and rb is not None else []
            if pairs:
                b["metrics"]["eta_vs_baseline"] = float(np.median([p.ratio for p in pairs]))
                b.setdefault("units", {})["eta_vs_baseline"] = ""
                b.setdefault("labels", {})["eta_vs_baseline"] = f"path length ratio l/l_{base} (same situations)"


# --- statistics ------------------------------------------------------------------------------------------
def median_ci(values: Sequence[float], n_resamples: int = 2000) -> tuple[float, float, float]:
    """The median with a 95 % percentile-bootstrap interval (the median itself when fewer than 2 values)."""
    from scipy.stats import bootstrap

    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    med = float(np.median(v))
    if len(v) < 2 or np.all(v == v[0]):
        return med, med, med
    res = bootstrap((v,), np.median, confidence_level=0.95, n_resamples=n_resamples, method="percentile",
                    random_state=np.random.default_rng(0))
    return med, float(res.confidence_interval.low), float(res.confidence_interval.high)


@dataclass
class Paired:
    """B against A over the seeds both have: count, median difference B - A and the Wilcoxon p-value."""

    n: int
    median_diff: float
    p: float


def paired_test(a: dict[int, float], b: dict[int, float]) -> Paired:
    """Wilcoxon signed-rank test of B - A paired by seed (p = 1 when every difference is zero)."""
    from scipy.stats import wilcoxon

    seeds = sorted(a.keys() & b.keys())
    d = np.array([b[s] - a[s] for s in seeds], dtype=float)
    if len(d) == 0:
        return Paired(0, math.nan, math.nan)
    # Differences at floating-point noise (the same path length summed in another order) are ties, not effects.
    scale = max((abs(v) for v in (*a.values(), *b.values()) if math.isfinite(v)), default=0.0)
    d[np.abs(d) <= 1e-9 * max(scale, 1.0)] = 0.0
    if np.all(d == 0):
        return Paired(len(d), 0.0, 1.0)
    return Paired(len(d), float(np.median(d)), float(wilcoxon(d).pvalue))


@dataclass
class SummaryRow:
    """One metric across the variants: median and interval and n per variant, paired tests vs the first."""

    key: str
    label: str
    unit: str
    stats: dict[str, tuple[float, float, float, int]]
    tests: dict[str, Paired]


def summary_rows(result: StudyResult) -> list[SummaryRow]:
    """Per-metric medians with 95 % intervals, and every variant against the baseline."""
    rows = []
    labels = [v.label for v in result.variants]
    for key in result.metric_keys:
        if PER_RUN_ONLY.match(key):
            continue
        per = {lab: result.values(key, lab) for lab in labels}
        stats = {lab: (*median_ci(list(vals.values())), len(vals)) for lab, vals in per.items()}
        tests = {lab: paired_test(per[labels[0]], per[lab]) for lab in labels[1:]}
        rows.append(SummaryRow(key, result.label(key), result.unit(key), stats, tests))  # type: ignore[arg-type]
    return rows


# --- reports ---------------------------------------------------------------------------------------------
def fmt(x: float) -> str:
    """Four significant digits, '—' for NaN."""
    if x is None or not math.isfinite(x):
        return "—"
    return f"{x:.4g}"


def fmt_p(p: float) -> str:
    if not math.isfinite(p):
        return "—"
    return f"{p:.2g}" if p >= 1e-4 else "<1e-4"


def cell(stats: tuple[float, float, float, int]) -> str:
    med, lo, hi, n = stats
    return f"{fmt(med)} [{fmt(lo)}, {fmt(hi)}] (n={n})" if n else "—"


def write_csv(result: StudyResult, path: Path) -> Path:
    """One row per run: variant, seed, settings, key, exit code, times, then every metric."""
    keys = result.metric_keys
    setting_keys = sorted({k for r in result.rows for k in r.get("settings", {})})
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["variant", "seed", *setting_keys, "key", "exit_code", "wall_s", "sim_s", *keys])
        for r in result.rows:
            m = r["metrics"]
            w.writerow([r["variant"], r["seed"], *(r.get("settings", {}).get(k, "") for k in setting_keys), r["key"],
                        r.get("exit_code", ""), f"{r.get('wall_s', 0.0):.2f}", r.get("sim_s", ""),
                        *("" if m.get(k) is None else m[k] for k in keys)])
    return path


def study_figures(result: StudyResult, summary: list[SummaryRow]) -> list[Path]:
    """Box plots of every summarised metric, and the first seed's trajectories and error and speed traces."""
    from swarmbus.analysis import figures
    from swarmbus.analysis.metrics import metrics_of

    fig_dir = result.out / "figures"
    labels = [v.label for v in result.variants]
    made: list[Path] = []
    values = {}
    for row in summary:
        per = {lab: list(result.values(row.key, lab).values()) for lab in labels}
        flat = [x for vals in per.values() for x in vals]
        if flat and max(flat) > min(flat) and not row.key.startswith("latency_") or row.key == "latency_mean_s":
            values[row.key] = per  # metrics that vary; the latency hops stay in the table
    units = {row.key: row.unit for row in summary}
    if len(labels) <= 12:
        box = figures.study_box_figure(values, labels, fig_dir / "metrics.png", units)
        if box is not None:
            made.append(box)
    first = result.seeds[0] if result.seeds else None
    runs = []
    for lab in labels[:6]:
        row = next((r for r in result.rows if r["variant"] == lab and r["seed"] == first), None)
        if row and Path(row.get("record", "")).exists():
            rec, m = metrics_of(row["record"])
            runs.append((lab, m))
            made.append(figures.trajectory_figure(rec, m, fig_dir / f"trajectory-{_slug(lab)}.png",
                                                  title=f"{lab}, seed {first}"))
    for key, ylabel, name in (("error_um", "distance error (um)", "error"), ("speed_um_s", "speed (um/s)", "speed")):
        p = figures.series_figure([m for _, m in runs], key, fig_dir / f"{name}.png", ylabel,
                                  labels=[lab for lab, _ in runs], title=f"{name}, seed {first}")
        if p is not None:
            made.append(p)
    return made


def sweep_figures(result: StudyResult, summary: list[SummaryRow], params: Sequence[str]) -> list[Path]:
    """Each headline metric against each varied parameter (one line per setting of the other parameters)."""
    from swarmbus.analysis import figures

    made = []
    by_key = {row.key: row for row in summary}
    for param in params:
        others = [p for p in params if p != param]
        xs = sorted({v.settings[param] for v in result.variants})
        for key in HEADLINE:
            row = by_key.get(key)
            if row is None:
                continue
            groups: dict[str, tuple[list[float], list[float], list[float]]] = {}
            for combo in itertools.product(*[sorted({v.settings[o] for v in result.variants}) for o in others]):
                name = ", ".join(f"{_short(o)}={c}" for o, c in zip(others, combo, strict=True))
                med, lo, hi = [], [], []
                for x in xs:
                    v = next((v for v in result.variants if v.settings[param] == x
                              and all(v.settings[o] == c for o, c in zip(others, combo, strict=True))), None)
                    s = row.stats.get(v.label) if v else None
                    med.append(s[0] if s else math.nan)
                    lo.append(s[1] if s else math.nan)
                    hi.append(s[2] if s else math.nan)
                groups[name] = (med, lo, hi)
            made.append(figures.sweep_figure(xs, groups, param, key, result.out / "figures" /
                                             f"sweep-{key}-vs-{_slug(_short(param))}.png", row.unit))
    return made


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text)


def failure_line(row: dict[str, Any]) -> str:
    """The line of a failed run's reason that says what went wrong (a traceback's last line)."""
    lines = [ln.strip() for ln in str(row.get("reason", "")).splitlines() if ln.strip()]
    if not lines:
        return "no reason recorded"
    return (lines[-1] if lines[0].startswith("Traceback") else lines[0])[:300]


def write_markdown(result: StudyResult, summary: list[SummaryRow], figures: Sequence[Path], command: str,
                   path: Path) -> Path:
    """The study report: what was run, the statistics table, the figures and the CSV."""
    labels = [v.label for v in result.variants]
    base = labels[0]
    lines = [f"# Study: {' vs '.join(labels) if len(labels) <= 4 else f'{len(labels)} variants'}", "",
             f"`{command}`", "",
             f"- seeds: {', '.join(map(str, result.seeds))}",
             "- variants: " + "; ".join(f"**{v.label}** = `{v.profile}`" +
                                         (f" with {v.settings}" if v.settings else "") for v in result.variants),
             f"- runs: {len(result.rows)} ({result.reused} reused), failed: "
             f"{sum(1 for r in result.rows if r.get('exit_code') != 0)}; wall time {result.wall_s:.1f} s",
             f"- written {datetime.now().astimezone().isoformat(timespec='seconds')}", "",
             "Median over seeds with its 95 % bootstrap confidence interval and the number of runs that have the "
             f"metric; Δ is the median paired difference against **{base}** (same seed), p the Wilcoxon "
             "signed-rank test over those pairs.", ""]
    head = ["metric", "unit", *labels]
    for lab in labels[1:]:
        head += [f"Δ {lab}", f"p {lab}"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in summary:
        cells = [row.label, row.unit, *(cell(row.stats[lab]) for lab in labels)]
        for lab in labels[1:]:
            t = row.tests[lab]
            cells += [fmt(t.median_diff), fmt_p(t.p)]
        lines.append("| " + " | ".join(cells) + " |")
    failed = [r for r in result.rows if r.get("exit_code") != 0]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- {r['variant']} seed {r['seed']}: {failure_line(r)}" for r in failed]
    lines += ["", "## Figures", ""]
    lines += [f"![{p.stem}]({p.relative_to(result.out)})" for p in figures]
    lines += ["", "Per-run metrics: [runs.csv](runs.csv); recordings in `runs/` (KEY.mcap, KEY.json).", ""]
    path.write_text("\n".join(lines))
    return path


def write_report(result: StudyResult, command: str, sweep_params: Sequence[str] = ()) -> tuple[list[SummaryRow], Path]:
    """Statistics, figures, CSV and the Markdown report into the study folder."""
    summary = summary_rows(result)
    write_csv(result, result.out / "runs.csv")
    figs = study_figures(result, summary)
    if sweep_params:
        figs += sweep_figures(result, summary, sweep_params)
    md = write_markdown(result, summary, figs, command, result.out / "report.md")
    return summary, md


# --- sweeps ----------------------------------------------------------------------------------------------
def parse_vary(text: str) -> tuple[str, list[Any]]:
    """``dotted.key=start:stop:step`` (stop included), ``dotted.key=a,b,c`` or ``dotted.key=value``."""
    key, sep, spec = text.partition("=")
    key = key.strip()
    if not sep or not key or not spec.strip():
        raise SwarmbusError(f"--vary {text!r}: expected KEY=START:STOP:STEP or KEY=A,B,C, e.g. "
                            f"--vary nodes.controller.params.c_d=0.5:2.0:0.25.")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise SwarmbusError(f"--vary {text!r}: a range is START:STOP:STEP with three numbers.")
        try:
            nums = [_literal(p) for p in parts]
            start, stop, step = (float(n) for n in nums)
        except (TypeError, ValueError):
            raise SwarmbusError(f"--vary {text!r}: START, STOP and STEP must be numbers.") from None
        if step <= 0 or stop < start:
            raise SwarmbusError(f"--vary {text!r}: STEP must be > 0 and STOP >= START.")
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        if count > 1000:
            raise SwarmbusError(f"--vary {text!r}: {count} values; at most 1000 per parameter.")
        values = [start + i * step for i in range(count)]
        if all(isinstance(n, int) for n in nums):
            return key, [int(round(v)) for v in values]
        return key, [round(v, 12) for v in values]
    return key, [_literal(p.strip()) for p in spec.split(",")]


def _literal(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def nested(key: str, value: Any) -> dict[str, Any]:
    """``a.b.c`` and a value as ``{"a": {"b": {"c": value}}}``."""
    out: Any = value
    for part in reversed(key.split(".")):
        out = {part: out}
    return out


def sweep_variants(profile: Path, varies: Sequence[str]) -> tuple[list[Variant], list[str]]:
    """The grid of a sweep as variants (labels ``c_d=0.5,k=2``), and the varied keys in order."""
    parsed = [parse_vary(v) for v in varies]
    keys = [k for k, _ in parsed]
    if len(set(keys)) != len(keys):
        raise SwarmbusError(f"--vary: a key is given twice ({', '.join(keys)}).")
    variants = []
    for combo in itertools.product(*[vals for _, vals in parsed]):
        overrides: dict[str, Any] = {}
        for k, val in zip(keys, combo, strict=True):
            overrides = deep_merge(overrides, nested(k, val))
        label = ",".join(f"{_short(k)}={val}" for k, val in zip(keys, combo, strict=True))
        variants.append(Variant(label, profile, overrides, dict(zip(keys, combo, strict=True))))
    return variants, keys


def compare_variants(profiles: Sequence[Path]) -> list[Variant]:
    """One variant per profile, labelled by its file name (the folder too where two names clash)."""
    stems = [p.stem for p in profiles]
    labels = stems if len(set(stems)) == len(stems) else [f"{p.parent.name}/{p.stem}" for p in profiles]
    return [Variant(lab, p) for lab, p in zip(labels, profiles, strict=True)]


def _end_with_parent() -> None:
    """Have the kernel stop this task host (SIGTERM: it stops its nodes) when the study that started it dies: a
    study terminated from outside (a scheduler, ``kill``) cannot end its runs itself, and they ran on for the
    rest of their duration. Linux only (prctl PR_SET_PDEATHSIG); elsewhere the run ends when it is done."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    parent = os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the study died before the request took effect
        sys.exit(1)


def main() -> None:
    """Entry point of a task's host process: the job as JSON on stdin."""
    _end_with_parent()
    job = json.loads(sys.stdin.read())
    try:
        _run_in_this_process(job)
    except SwarmbusError as exc:
        Path(job["result"]).write_text(json.dumps({**_identity(job), "exit_code": 2, "reason": str(exc),
                                                   "metrics": {}, "units": {}, "labels": {}, "problems": [],
                                                   "wall_s": 0.0}))


if __name__ == "__main__":
    main()
