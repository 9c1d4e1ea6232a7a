"""Planner benchmark runs as OMPL benchmark logs, the text format of ``ompl::tools::Benchmark``.

One log per world (an OMPL "experiment"), every planner configuration with its runs and the properties
OMPL records (time, solved, length, graph states, clearance, status) plus the ratio to the exact optimum
and the warm time. ``ompl_benchmark_statistics.py`` (shipped with the ``ompl`` package) reads the logs into
an SQLite database that Planner Arena opens::

    ompl_benchmark_statistics -d planners.db bench-planners/ompl/*.log
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from swarmbus.analysis.planner_bench import Run

#: The ``status`` enum of every run.
STATUS = ("Exact solution", "No solution", "Crash")
#: Run properties: name, OMPL type and how to read it off a run.
PROPERTIES = (
    ("time", "REAL", lambda r: r.time_s),
    ("solved", "BOOLEAN", lambda r: int(r.solved)),
    ("length", "REAL", lambda r: r.length_um),
    ("graph states", "INTEGER", lambda r: r.graph_states),
    ("clearance", "REAL", lambda r: r.clearance_um if r.solved else math.nan),
    ("status", "ENUM", lambda r: 2 if r.crashed else (0 if r.solved else 1)),
    ("correct solution", "BOOLEAN", lambda r: int(r.keeps_buffer)),
    ("ratio to optimum", "REAL", lambda r: r.ratio),
    ("optimum length", "REAL", lambda r: r.optimum_um),
    ("warm time", "REAL", lambda r: r.warm_time_s),
    ("cpu time", "REAL", lambda r: r.cpu_s),
    ("query", "INTEGER", lambda r: r.query),
    ("seed", "INTEGER", lambda r: r.seed),
)


def _value(v: float | int) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return "nan"
    return repr(float(v)) if isinstance(v, float) else str(int(v))


def log_text(world: str, family: str, runs: Sequence[Run], settings: dict[str, str], version: str = "",
             total_time_s: float = 0.0) -> str:
    """The OMPL benchmark log of one world's runs; ``settings`` are the common properties of each planner
    label (its parameters)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        version = version or dist_version("swarmbus")
    except PackageNotFoundError:
        version = "0"
    planners = list(dict.fromkeys(r.planner for r in runs))
    per_planner = max((sum(r.planner == p for r in runs) for p in planners), default=0)
    out = [f"swarmbus version {version}", f"Experiment {world}", "1 experiment properties",
           f"family TEXT = {family}", f"Running on {platform.node() or 'localhost'}",
           f"Starting at {time.strftime('%Y-%m-%d %H:%M:%S')}", "<<<|",
           f"swarmbus bench planners: world {world} (family {family})", "|>>>", "<<<|",
           f"{platform.processor() or platform.machine()}", "|>>>", "0 is the random seed",
           f"{max((r.time_s for r in runs), default=0.0):.6f} seconds per run", "0 MB per run",
           f"{per_planner} runs per planner", f"{total_time_s:.6f} seconds spent to collect the data",
           "1 enum types", "status|" + "|".join(STATUS), f"{len(planners)} planners"]
    for p in planners:
        own = [r for r in runs if r.planner == p]
        common = [f"{k} = {v}" for k, v in sorted({"planner": p, **dict(_settings(settings.get(p, "")))}.items())]
        out.append("geometric_" + p.replace(" ", "_"))
        out.append(f"{len(common)} common properties")
        out.extend(common)
        out.append(f"{len(PROPERTIES)} properties for each run")
        out.extend(f"{name} {kind}" for name, kind, _ in PROPERTIES)
        out.append(f"{len(own)} runs")
        out.extend("".join(f"{_value(get(r))}; " for _, _, get in PROPERTIES) for r in own)
        out.append(".")
    return "\n".join(out) + "\n"


def _settings(text: str) -> list[tuple[str, str]]:
    return [tuple(item.split("=", 1)) for item in text.split(",") if "=" in item]  # type: ignore[misc]


def write_logs(runs: Sequence[Run], out_dir: Path, settings: dict[str, str] | None = None) -> list[Path]:
    """One OMPL benchmark log per world in ``out_dir``; returns the files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for world in dict.fromkeys(r.world for r in runs):
        own = [r for r in runs if r.world == world]
        path = out_dir / f"{world}.log"
        total = sum(r.time_s + r.warm_time_s for r in own)
        path.write_text(log_text(world, own[0].family, own, settings or {}, total_time_s=total))
        paths.append(path)
    return paths
