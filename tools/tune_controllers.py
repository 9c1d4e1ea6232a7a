"""Tune the ``sm`` and ``pid`` controllers by the same procedure and budget, and store the gains in profiles.

Reads the study's base profile (default profiles/ab/circle-base.toml: simulator params including
command_latency_s, clock step, world, the truth detector's noise, the fixed_path circle and the controllers'
shared params), so every evaluation simulates exactly the profile's conditions, in-process over the simulator's physics (:mod:`swarmbus_plugins.controllers.loop`).
Both controllers get ``--global`` Sobol points and ``--local`` compass-search evaluations over the same
``--tune-seeds``; then both are scored on ``--eval-seeds`` (disjoint from the tuning seeds) and, with
``--write``, the gains go into gains/sm.toml and gains/pid.toml next to the base, which circle-*.toml,
fig8-*.toml and planner-base.toml extend.

    .venv/bin/python tools/tune_controllers.py --global 128 --local 64 --tune-seeds 4 --eval-seeds 10 --write

(about 4.5 min of CPU for both controllers on this machine). The base's detector must be ``truth``: its
noise is simulated in-process with the node's own noise stream; tools/verify_fig7.py then checks the tuned
pair with real ``swarmbus up`` runs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from swarmbus_plugins.controllers import loop, tuning
from swarmbus_plugins.detectors.truth import TruthDetector
from swarmbus_plugins.paths.fixed import FixedPath, build_points
from swarmbus_plugins.simulator.node import Simulator, swarm_model

from swarmbus.config.profile import load_raw
from swarmbus.config.world_source import resolve_world
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.geometry import polyline_length
from swarmbus.contract.params import build_params

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASE = ROOT / "profiles" / "ab" / "circle-base.toml"


def study_from_profile(base: Path, duration_s: float, max_weight: float) -> tuning.Study:
    """The :class:`tuning.Study` a base profile describes (simulator, clock, world, path, shared params)."""
    data = load_raw(base)
    nodes = data["nodes"]
    sim_spec = next(n for n in nodes.values() if n.get("plugin") == "simulator")
    path_spec = next(n for n in nodes.values() if n.get("plugin") == "fixed_path")
    sp = build_params(Simulator, sim_spec.get("params", {}), where=f"{base}: simulator.params")
    model = swarm_model(sp)
    det_spec = next((n for n in nodes.values() if n.get("plugin") in ("truth", "blob")), {})
    if det_spec.get("plugin") != "truth":
        raise SwarmbusError(f"{base}: the tuner simulates the 'truth' detector (with its noise_um and "
                            f"heading_noise_rad) in-process; the profile's detector is "
                            f"{det_spec.get('plugin')!r}. Use plugin = \"truth\" in the base profile.")
    dp = build_params(TruthDetector, det_spec.get("params", {}), where=f"{base}: detector.params")
    step_s = float(data.get("clock", {}).get("step_s", 0.1))
    sim_rate = float(sim_spec.get("rate_hz", Simulator.default_rate_hz))
    rig = loop.Rig(step_s=step_s, fps=sim_rate, detect_noise_um=dp.noise_um,
                   detect_heading_noise_rad=dp.heading_noise_rad, latency_s=sp.command_latency_s, model=model,
                   substep_s=sp.substep_s)
    world = resolve_world(data["world"], Path(data.get("_world_dir", base.parent)), where=f"{base}: [world]")
    pts = build_points(build_params(FixedPath, path_spec.get("params", {}), where=f"{base}: fixed_path.params"),
                       world)
    shared = dict(next((n.get("params", {}) for k, n in nodes.items() if k == "controller"), {}))
    nominal_s = polyline_length(pts) / model.v_max_um_s
    return tuning.Study(pts, rig, duration_s=duration_s, shared=shared, max_weight=max_weight,
                        time_budget_s=1.5 * nominal_s, world=world,
                        start_um=tuple(sp.start_um) if sp.start_um else None,
                        start_heading_rad=sp.start_heading_rad)


def profile_text(plugin: str, base_name: str, gains: dict[str, float], tuned: tuning.TuneResult,
                 evaluated: tuning.Score, command: str, eval_seeds: list[int]) -> str:
    """The gains file (profiles/ab/gains/PLUGIN.toml) that every study using this controller extends."""
    lines = [
        f"# The {plugin.upper()} controller with its gains tuned for the Fig. 7 circle ({base_name}); every study that",
        "# uses this controller extends this file, so the gains live in one place. Written by tools/tune_controllers.py.",
        f"# Gains tuned by: {command}",
        f"# Tuning cost {tuned.score.cost:.3f} over {len(tuned.score.mean_um)} seeds after "
        f"{len(tuned.history)} evaluations; over seeds {eval_seeds[0]}..{eval_seeds[-1]}: mean distance error "
        f"{np.mean(evaluated.mean_um):.2f} um, max {np.max(evaluated.max_um):.2f} um.",
        "",
        "[nodes.controller]",
        f'plugin = "{plugin}"',
        "",
        "[nodes.controller.params]",
    ]
    lines += [f"{k} = {float(f'{v:.6g}')!r}" for k, v in gains.items()]
    return "\n".join(lines) + "\n"


def score_figures(score: tuning.Score) -> dict[str, Any]:
    """Pooled and per-seed error figures, finish times and cost of a score, for the report."""
    return {"mean_um": float(np.mean(score.mean_um)), "max_um": float(np.max(score.max_um)),
            "mean_of_max_um": float(np.mean(score.max_um)), "per_seed_mean_um": score.mean_um,
            "per_seed_max_um": score.max_um, "finish_s": score.finish_s, "cost": score.cost}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, default=DEFAULT_BASE, help="the study's base profile")
    ap.add_argument("--controllers", nargs="+", default=["sm", "pid"], choices=sorted(tuning.SPACES))
    ap.add_argument("--global", dest="n_global", type=int, default=64, help="Sobol evaluations per controller")
    ap.add_argument("--local", dest="n_local", type=int, default=32, help="compass-search evaluations")
    ap.add_argument("--tune-seeds", type=int, default=3, help="seeds per evaluation (1..N)")
    ap.add_argument("--eval-seeds", type=int, default=10, help="seeds of the final scoring (101..100+N)")
    ap.add_argument("--duration", type=float, default=150.0, help="longest simulated run (s)")
    ap.add_argument("--max-weight", type=float, default=0.25, help="cost = mean error + this * max error")
    ap.add_argument("--search-seed", type=int, default=0, help="seed of the Sobol scrambling")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--write", action="store_true", help="write gains/<prefix><controller>.toml next to the base")
    ap.add_argument("--gains-prefix", default="", help="prefix of the gains files written (e.g. paper- for the "
                    "paper rig's gains/paper-sm.toml, so the existing studies' gains stay)")
    ap.add_argument("--report", type=Path, help="write a JSON report of the tuning and the scores here")
    args = ap.parse_args(argv)
    study = study_from_profile(args.base.resolve(), args.duration, args.max_weight)
    tune_seeds = list(range(1, args.tune_seeds + 1))
    eval_seeds = list(range(101, 101 + args.eval_seeds))
    command = "tools/tune_controllers.py " + " ".join(argv if argv is not None else sys.argv[1:])
    report: dict[str, Any] = {"command": command, "tune_seeds": tune_seeds, "eval_seeds": eval_seeds}
    for plugin in args.controllers:
        t0 = time.perf_counter()
        res = tuning.tune(plugin, study, tune_seeds, args.n_global, args.n_local, args.search_seed, args.jobs)
        scored = tuning.evaluate(plugin, res.gains, study, eval_seeds)
        s = score_figures(scored)
        print(f"{plugin:>4}: gains {json.dumps({k: float(f'{v:.4g}') for k, v in res.gains.items()})}")
        print(f"      tuning cost {res.score.cost:.3f} ({len(res.history)} evaluations, "
              f"{time.perf_counter() - t0:.0f} s); over {len(eval_seeds)} seeds: mean error {s['mean_um']:.2f} um,"
              f" max {s['max_um']:.2f} um (mean of per-seed max {s['mean_of_max_um']:.2f} um), "
              f"lap {np.nanmean(scored.finish_s):.1f} s", flush=True)
        report[plugin] = {"gains": res.gains, "tuning_cost": res.score.cost, "evaluations": len(res.history),
                          "eval": s, "history": res.history}
        if args.write:
            out = args.base.parent / "gains" / f"{args.gains_prefix}{plugin}.toml"
            out.write_text(profile_text(plugin, args.base.name, res.gains, res, scored, command, eval_seeds))
            print(f"      wrote {out}")
    if "sm" in report and "pid" in report:
        sm, pid = report["sm"]["eval"], report["pid"]["eval"]
        ratio_mean = sm["mean_um"] / pid["mean_um"] if pid["mean_um"] > 0 else math.inf
        ratio_max = sm["max_um"] / pid["max_um"] if pid["max_um"] > 0 else math.inf
        print(f"SM/PID: mean error ratio {ratio_mean:.2f} (target <= 0.5), max error ratio {ratio_max:.2f} "
              f"(target <= 0.35)")
        report["ratios"] = {"mean": ratio_mean, "max": ratio_max}
    if args.report:
        args.report.write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
