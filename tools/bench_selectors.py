"""Benchmark of the predictive selectors and of target prediction (docs/strategies.md).

1. Selection compute per cycle: the `intercept` and `tour` node wrappers (the code a run executes, on an
   in-memory node) decide on one ``candidates`` message with three active targets; the wall time of the
   decision (``select_time_s``: forecasts, meetings, order) per case. Hand-made cases (fixed situations in
   maze-default) are reported apart from cases drawn fresh from a seeded generator (random free swarm and
   target places, random headings at 16 um/s) in maze-default and maze-hard.
2. Prediction error against the simulator: from the true state of generated targets (the simulator's own
   seeded starts), predicted 5 s and 20 s ahead in both tracing modes, against the simulator's substep
   physics; and, given recordings (``--runs``), from the detector's estimates against their ``truth``.

    nice -n 10 .venv/bin/python tools/bench_selectors.py --cases 40 --runs study/runs/*.mcap --json out.json
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from swarmbus_plugins.prediction import Arena, trajectory
from swarmbus_plugins.prediction.accuracy import prediction_errors
from swarmbus_plugins.selectors import InterceptSelector, TourSelector
from swarmbus_plugins.simulator.physics import Setup, Simulation, TargetState, step_target

from swarmbus.config.world_source import open_world, resolve_world
from swarmbus.contract.messages import Candidates, PlannedPath, Swarm, Target, Targets
from swarmbus.contract.testing import make_plugin
from swarmbus.record.mcap_file import read_recording

#: Horizons of the recorded runs' prediction check: the issue's 5 s and 20 s, and the minute-scale horizons a
#: visiting order of three targets reckons over.
RUN_HORIZONS_S = (5, 20, 60, 120)

HAND_MADE = [  # swarm (x, y), then three targets (x, y, heading rad), maze-default
    ((300.0, 300.0), [(2700.0, 300.0, math.pi / 2), (300.0, 2700.0, 0.0), (1500.0, 1500.0, -math.pi / 4)]),
    ((1500.0, 900.0), [(400.0, 900.0, math.pi), (2600.0, 900.0, 0.0), (1500.0, 2700.0, math.pi / 2)]),
    ((2700.0, 2700.0), [(300.0, 300.0, 0.3), (2700.0, 300.0, 2.0), (300.0, 2700.0, -1.0)]),
]


def free_point(world: Any, rng: np.random.Generator, clearance_um: float) -> tuple[float, float]:
    raster = world.raster(5.0)
    while True:
        p = rng.uniform((0.0, 0.0), world.size_um)
        if raster.clearance_at(p[None])[0] >= clearance_um:
            return float(p[0]), float(p[1])


def generated(world: Any, seed: int) -> tuple[tuple[float, float], list[tuple[float, float, float]]]:
    rng = np.random.default_rng(seed)
    swarm = free_point(world, rng, 180.0)
    return swarm, [(*free_point(world, rng, 110.0), float(rng.uniform(-math.pi, math.pi))) for _ in range(3)]


def decision_time(cls: type, world: Any, case: tuple[tuple[float, float], list[tuple[float, float, float]]],
                  plugins: dict) -> tuple[float, float]:
    """Wall and CPU time of one decision of a started selector node on this case (travel map built already);
    the CPU time (of this thread) is what the decision costs on a machine shared with other work."""
    if cls not in plugins:
        plugins[cls] = make_plugin(cls, world=world)
    plugin, node = plugins[cls]
    plugin.current = None
    (sx, sy), targets = case
    stamp = 10_000_000_000
    plugin.on_message("swarm", Swarm(stamp_ns=stamp, x_um=sx, y_um=sy, length_um=200.0, confidence=1.0))
    plugin.on_message("targets", Targets(stamp_ns=stamp, targets=[
        Target(id=i, x_um=x, y_um=y, radius_um=104.0, vx_um_s=16.0 * math.cos(a), vy_um_s=16.0 * math.sin(a))
        for i, (x, y, a) in enumerate(targets)]))
    paths = [PlannedPath(target_id=i, points_um=[(sx, sy), (x, y)], length_um=math.hypot(x - sx, y - sy),
                         plan_time_s=0.0) for i, (x, y, _) in enumerate(targets)]
    cpu0 = time.thread_time()
    plugin.on_message("candidates", Candidates(stamp_ns=stamp, paths=paths, sigma_h_um=175.0))
    return float(node.last("path").select_time_s), time.thread_time() - cpu0


def bench_selection(n_cases: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("maze-default", "maze-hard"):
        world = open_world(name)
        plugins: dict = {}
        sets = {"generated": [generated(world, 1000 + k) for k in range(n_cases)]}
        if name == "maze-default":
            sets["hand-made"] = HAND_MADE
        for label, cases in sets.items():
            for cls in (InterceptSelector, TourSelector):
                times = np.array([decision_time(cls, world, c, plugins) for c in cases]) * 1e3
                wall, cpu = times[:, 0], times[:, 1]
                out[f"{cls.name}/{name}/{label}"] = {
                    "cases": len(cases), "wall_median_ms": float(np.median(wall)),
                    "wall_p95_ms": float(np.percentile(wall, 95)), "wall_max_ms": float(wall.max()),
                    "cpu_median_ms": float(np.median(cpu)), "cpu_p95_ms": float(np.percentile(cpu, 95)),
                    "cpu_max_ms": float(cpu.max())}
    return out


def bench_model(n_seeds: int) -> dict[str, Any]:
    """Prediction from the true state against the simulator's physics (targets as the simulator starts them)."""
    out: dict[str, Any] = {}
    modes = {"exact": dict(min_step_um=0.1, margin_px=1.5), "fast": dict(min_step_um=0.5, margin_px=0.0)}
    for name in ("maze-default", "maze-hard", "open"):
        world = open_world(name)
        arena = Arena(world)
        errs: dict[tuple[str, int], list[float]] = {(m, h): [] for m in modes for h in (5, 20)}
        cost: dict[str, list[float]] = {m: [] for m in modes}
        for seed in range(n_seeds):
            sim = Simulation(world, setup=Setup(n_targets=3), seed=2000 + seed)
            for t in sim.targets:
                st = TargetState(t.id, t.x_um, t.y_um, t.vx_um_s, t.vy_um_s, t.radius_um)
                for _ in range(4):
                    trajs = {}
                    for m, kw in modes.items():
                        t0 = time.perf_counter()
                        trajs[m] = trajectory(arena, st.x_um, st.y_um, st.vx_um_s, st.vy_um_s, st.radius_um, 20.0,
                                              **kw)
                        cost[m].append(time.perf_counter() - t0)
                    for step in range(1, 2001):
                        step_target(st, sim.walls, 0.01)
                        if step in (500, 2000):
                            for m, tr in trajs.items():
                                (px, py), = tr.at(step / 100)
                                errs[(m, step // 100)].append(math.hypot(px - st.x_um, py - st.y_um))
        for (m, h), e in errs.items():
            a = np.array(e)
            out[f"{name}/{m}/{h}s"] = {"n": len(a), "median_um": float(np.median(a)), "p90_um": float(np.percentile(a, 90)),
                                       "p95_um": float(np.percentile(a, 95)), "max_um": float(a.max()),
                                       "trace_ms_per_20s": float(np.median(cost[m]) * 1e3)}
    return out


def bench_runs(paths: list[str]) -> dict[str, Any]:
    """Prediction from the detector's targets in recorded runs against their truth, per selector variant."""
    by: dict[str, dict[int, list[float]]] = {}
    for p in paths:
        rec = read_recording(p, topics={"targets", "truth"})
        meta = rec.metadata.get("profile", {})
        profile = json.loads(meta.get("resolved", "{}"))
        if "world" not in profile:
            continue
        arena = Arena(resolve_world(profile["world"], Path(meta.get("path", ".")).parent))
        variant = rec.metadata.get("run", {}).get("variant", "run")
        targets = [m.data for m in rec.messages if m.topic == "targets"]
        truth = [m.data for m in rec.messages if m.topic == "truth"]
        for h in RUN_HORIZONS_S:
            by.setdefault(variant, {}).setdefault(h, []).extend(prediction_errors(arena, targets, truth, h).tolist())
    out: dict[str, Any] = {}
    for variant, hs in sorted(by.items()):
        for h, e in hs.items():
            a = np.array(e)
            if len(a):
                out[f"{variant}/{h}s"] = {"n": len(a), "median_um": float(np.median(a)),
                                          "p90_um": float(np.percentile(a, 90)), "p95_um": float(np.percentile(a, 95)),
                                          "max_um": float(a.max())}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=40, help="generated selection cases per world")
    ap.add_argument("--seeds", type=int, default=10, help="simulator seeds for the prediction model check")
    ap.add_argument("--runs", nargs="*", default=[], help="recordings whose detected targets are checked")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    results = {"selection": bench_selection(args.cases), "model": bench_model(args.seeds), "runs": bench_runs(args.runs)}
    for part, rows in results.items():
        print(f"## {part}")
        for key, row in rows.items():
            print(f"{key:45s} " + "  ".join(f"{k} {v:.3g}" for k, v in row.items()))
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
