"""ORRT* replanning against moving targets through the planner node (:func:`bench_moving`), to measure what
the warm start (``reuse_previous``) does to length, plan time and the replanning rate, beside cold planning
(Algorithm 1 every cycle). Used by ``tools/bench_planners.py moving``; the single-query planner benchmark
lives in the core (:mod:`swarmbus.analysis.planner_bench`, ``swarmbus bench planners``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .base import query_seed
from .geometry import TOL_UM, Workspace, path_length
from .plugins import ORRTStar
from .visgraph import cached_graph


def load_world(spec: str) -> Any:
    """A world from a TOML file path or a registered world name."""
    from swarmbus.config.world_source import resolve_world

    key = "file" if spec.endswith(".toml") or Path(spec).exists() else "name"
    return resolve_world({key: spec}, Path.cwd(), where=f"world {spec!r}")


def make_queries(ws: Workspace, sigma_um: float, count: int, seed: int, start: Sequence[float] | None) -> list:
    """``count`` start-goal pairs that respect the buffer, are far apart and cannot see each other; the first
    starts at the maze's suggested start (when it has one) and ends at the free point farthest from it."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform([0, 0], [ws.width_um, ws.height_um], size=(4000, 2))
    pts = pts[ws.points_valid(pts, sigma_um)]
    graph = cached_graph(ws, sigma_um, 16)
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    if start is not None:
        s = ws.snap(start, sigma_um)
        if s is not None:
            far = pts[np.argsort(-np.linalg.norm(pts - s, axis=1))]
            for g in far[:50]:
                if graph.shortest_path(s, g) is not None:
                    pairs.append((s, g))
                    break
    diag = float(np.hypot(ws.width_um, ws.height_um))
    for _ in range(20000):
        if len(pairs) >= count or len(pts) < 2:
            break
        a, b = pts[rng.integers(len(pts), size=2)]
        if np.linalg.norm(a - b) < 0.4 * diag or ws.segment_valid(a, b, sigma_um):
            continue
        if graph.shortest_path(a, b) is not None:
            pairs.append((a, b))
    return pairs[:count]


def _moved(points: np.ndarray, along_um: float) -> np.ndarray:
    """The point ``along_um`` along a polyline from its start."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    k = int(np.searchsorted(cum, along_um, side="right") - 1)
    if k >= len(seg):
        return points[-1]
    t = (along_um - cum[k]) / max(seg[k], 1e-12)
    return points[k] + t * (points[k + 1] - points[k])


@dataclass
class Replan:
    """One target's plan in one cycle of a moving-target sequence."""

    maze: str
    query: int
    seed: int
    cycle: int
    target: int
    mode: str
    time_s: float
    cycle_cpu_s: float
    solved: bool
    length_um: float
    optimum_um: float
    ratio: float
    violation: bool


def _step_target(ws: Workspace, p: np.ndarray, sigma: float, rng: np.random.Generator,
                 move_um: tuple[float, float]) -> np.ndarray:
    """A target moved by a random 10-40 um (``move_um``) step in a random direction that keeps the buffer."""
    for _ in range(16):
        ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(*move_um)
        q = p + dist * np.array([np.cos(ang), np.sin(ang)])
        if ws.segment_valid(p, q, sigma):
            return q
    return p


def bench_moving(worlds: Sequence[str] = ("maze-default", "maze-easy", "maze-hard"), seeds: int = 3,
                 queries: int = 1, cycles: int = 20, targets: int = 3, move_um: tuple[float, float] = (10.0, 40.0),
                 swarm_length_um: float = 200.0, params: dict[str, Any] | None = None,
                 progress: Callable[[int, int, str], None] | None = None) -> list[Replan]:
    """Live replanning against moving targets through the real ORRT* planner node (``params``): per maze,
    query and seed, ``targets`` targets (the query's goal and random free points) and the swarm at the
    query's start; every cycle the node plans to each target, then the swarm moves 10-40 um along the
    shortest candidate and every target 10-40 um in a random direction. Records each plan's wall time and
    whether it was warm (from the previous path) or cold, and its ratio to the exact optimum."""
    from swarmbus.contract.messages import Swarm, Target, Targets
    from swarmbus.contract.testing import make_plugin

    params = {"c_h": 1.75, "reuse_previous": True} | dict(params or {})
    sigma = params["c_h"] * swarm_length_um / 2
    out: list[Replan] = []
    jobs = []
    for name in worlds:
        world = load_world(name)
        ws = Workspace.from_world(world)
        for qi, (s, g) in enumerate(make_queries(ws, sigma, queries, query_seed(7, len(name)), world.start_um)):
            jobs.extend((name, world, ws, qi, s, g, seed) for seed in range(seeds))
    for done, (name, world, ws, qi, s, g, seed) in enumerate(jobs):
        if progress:
            progress(done, len(jobs), f"{name} q{qi} s{seed} moving")
        rng = np.random.default_rng(query_seed(seed, qi, 2))
        free = rng.uniform([0, 0], [ws.width_um, ws.height_um], size=(400, 2))
        free = free[ws.points_valid(free, sigma)]
        goals = [np.asarray(g, float)] + [free[i] for i in rng.choice(len(free), targets - 1, replace=False)]
        plugin, node = make_plugin(ORRTStar, params, world=world, seed=seed)
        swarm = np.asarray(s, float)
        graph = cached_graph(ws, sigma, 16)
        for cycle in range(cycles):
            stamp = cycle * 500_000_000
            plugin.on_message("swarm", Swarm(stamp_ns=stamp, x_um=float(swarm[0]), y_um=float(swarm[1]),
                                             length_um=swarm_length_um))
            plugin.on_message("targets", Targets(stamp_ns=stamp, targets=[
                Target(id=i, x_um=float(p[0]), y_um=float(p[1]), radius_um=50.0) for i, p in enumerate(goals)]))
            t0 = time.process_time()
            plugin.on_tick(stamp)
            cpu = time.process_time() - t0
            msg = node.last("candidates")
            for path in msg.paths:
                opt = graph.shortest_path(swarm, goals[path.target_id])
                optimum = path_length(opt) if opt is not None else float("nan")
                warm = plugin.warm_counts.get(path.target_id, 0) > 0
                out.append(Replan(name, qi, seed, cycle, path.target_id, "warm" if warm else "cold", path.plan_time_s,
                                  cpu, path.success, path.length_um, optimum,
                                  path.length_um / optimum if path.success else float("nan"),
                                  bool(path.success and path.min_clearance_um < sigma - TOL_UM)))
            ok = [p for p in msg.paths if p.success]
            if ok:
                best = np.array(min(ok, key=lambda p: p.length_um).points_um)
                swarm = _moved(best, float(rng.uniform(*move_um)))
            goals = [_step_target(ws, p, sigma, rng, move_um) for p in goals]
    if progress:
        progress(len(jobs), len(jobs), "done")
    return out


def summarize_moving(replans: Sequence[Replan]) -> list[dict[str, Any]]:
    """One row per mode (cold, warm, all): plans, success, ratio to the optimum, plan times, violations; and
    the planning CPU time per cycle (all targets)."""
    rows = []
    for mode in ("cold", "warm", "all"):
        rs = [r for r in replans if mode in ("all", r.mode)]
        if not rs:
            continue
        ratios = [r.ratio for r in rs if r.solved]
        times = sorted(r.time_s for r in rs)
        cycles = sorted({(r.maze, r.query, r.seed, r.cycle): r.cycle_cpu_s for r in rs}.values())
        rows.append({"mode": mode, "plans": len(rs), "solved": sum(r.solved for r in rs) / len(rs),
                     "ratio_median": statistics.median(ratios) if ratios else float("nan"),
                     "ratio_max": max(ratios) if ratios else float("nan"),
                     "time_median_s": statistics.median(times), "time_p95_s": _p95(times),
                     "time_max_s": times[-1], "violations": sum(r.violation for r in rs),
                     "cycle_cpu_median_s": statistics.median(cycles), "cycle_cpu_max_s": cycles[-1],
                     "rate_hz": 1.0 / statistics.median(cycles) if statistics.median(cycles) > 0 else float("inf")})
    return rows


def _p95(sorted_values: Sequence[float]) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(np.ceil(0.95 * len(sorted_values))) - 1)]


def moving_table(rows: Sequence[dict[str, Any]]) -> Any:
    """A rich table of :func:`summarize_moving` rows."""
    from rich.table import Table

    t = Table(title="ORRT* replanning against moving targets (ratio = length / exact optimum)")
    for col in ("mode", "plans", "solved", "ratio med", "ratio max", "time med", "time p95", "time max", "viol.",
                "cycle cpu med", "cycle cpu max"):
        t.add_column(col, justify="left" if col == "mode" else "right")
    for r in rows:
        t.add_row(r["mode"], str(r["plans"]), f"{100 * r['solved']:.0f} %", f"{r['ratio_median']:.4f}",
                  f"{r['ratio_max']:.4f}", f"{1000 * r['time_median_s']:.1f} ms", f"{1000 * r['time_p95_s']:.1f} ms",
                  f"{1000 * r['time_max_s']:.1f} ms", str(r["violations"]),
                  f"{1000 * r['cycle_cpu_median_s']:.1f} ms", f"{1000 * r['cycle_cpu_max_s']:.1f} ms")
    return t


def save_moving(replans: Sequence[Replan], out_dir: Path) -> dict[str, Path]:
    """Write the moving-target plans (CSV) and their summary (JSON) into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"runs": out_dir / "moving_runs.csv", "summary": out_dir / "moving_summary.json"}
    with paths["runs"].open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=[f.name for f in dataclasses.fields(Replan)])
        writer.writeheader()
        writer.writerows(dataclasses.asdict(r) for r in replans)
    paths["summary"].write_text(json.dumps({"summary": summarize_moving(replans)}, indent=1))
    return paths
