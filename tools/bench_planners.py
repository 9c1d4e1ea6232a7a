#!/usr/bin/env python
"""Planner benchmarks beyond the standard table of ``swarmbus bench planners`` (which this script also runs):

    nice -n 10 .venv/bin/python tools/bench_planners.py table --out bench-planners      # = swarmbus bench planners
    nice -n 10 .venv/bin/python tools/bench_planners.py eta --rate-hz 2 --out bench-eta  # Fig. 6 eta at matched budgets
    nice -n 10 .venv/bin/python tools/bench_planners.py calibrate --out bench-eta       # Fig. 6 iteration budgets
    nice -n 10 .venv/bin/python tools/bench_planners.py replay-eta study-fig6 --replace P.toml ...  # Fig. 6 eta
    nice -n 10 .venv/bin/python tools/bench_planners.py moving --cycles 20 --seeds 3    # warm start vs cold, live

``eta``: ORRT* cold on the worlds, then OMPL's RRT* with a CPU-time budget equal to ORRT*'s median CPU time
per plan and with the paper's replanning period (1 / rate), each with the buffer (c_h = 1.75) and without (c_h =
0, the paper's basic RRT*); eta = l_RRT* / l_ORRT* per query and seed, by world family.
``calibrate``: the iteration budgets of the Fig. 6 profiles (profiles/ab/planner-rrt-*.toml). In the study's
world it measures ORRT*'s CPU time per cold plan and how many iterations OMPL's RRT* (with and without the
buffer) runs in that CPU time and in the replanning period; the profiles give RRT* those counts as a hard
budget (``iterations = max_iterations = N``), which a fixed seed reproduces exactly, unlike a time budget.
``replay-eta``: eta over every situation of a study's baseline runs. Each recorded run of the first profile
of a ``swarmbus compare`` folder (ORRT*) is replayed under the sim clock into the planner of each
``--replace`` profile, so both planners answer the very same swarm and target positions at every cycle
(a closed-loop comparison pairs only the plans made before the two runs part ways, mostly the first).
``moving``: ORRT* replanning against moving targets through the planner node, with and without warm start
(``reuse_previous``): length ratio to the optimum, plan times, and the replanning rate the CPU time allows.
"""

from __future__ import annotations

import csv
import json
import statistics
from pathlib import Path

import typer

from swarmbus.cli.bench import planners as table_command

app = typer.Typer(no_args_is_help=True)
app.command("table")(table_command)


@app.command("eta")
def eta_study(worlds: list[str] = typer.Option(["builtin", "corpus"], "--worlds"),
              queries: int = typer.Option(2, "--queries"), seeds: int = typer.Option(2, "--seeds"),
              rate_hz: float = typer.Option(2.0, "--rate-hz", help="The paper's replanning rate."),
              out: Path = typer.Option(Path("bench-eta"), "--out")) -> None:
    """eta = l_RRT* / l_ORRT* at equal planning time and at the paper's replanning period."""
    from swarmbus.analysis import planner_bench as pb

    cases = pb.resolve_worlds(worlds)
    kw = dict(seeds=seeds, queries=queries, warm=False)
    orrt = pb.bench_planners(cases, [pb.parse_planner("orrt_star")], **kw)
    t_match = statistics.median(r.cpu_s for r in orrt)
    budgets = {"equal time": t_match, "replanning period": 1.0 / rate_hz}
    specs = [pb.parse_planner(f"rrt_star:c_h={c_h},cpu_budget_s={b:.4f}") for b in budgets.values()
             for c_h in (1.75, 0.0)]
    rrt = pb.bench_planners(cases, specs, **kw)
    rows = pb.eta(orrt + rrt)
    out.mkdir(parents=True, exist_ok=True)
    (out / "eta.json").write_text(json.dumps({"budgets_s": budgets, "eta": rows,
                                              "summary": pb.summarize(orrt + rrt)}, indent=1))
    typer.echo(f"ORRT* median CPU time per plan {1000 * t_match:.0f} ms; CPU budgets {budgets}")
    typer.echo("| family | RRT* | eta median | eta range | n |\n|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (r["family"] != "all", r["family"], r["planner"])):
        typer.echo(f"| {r['family']} | {r['planner']} | {r['eta_median']:.3f} | {r['eta_min']:.3f}-"
                   f"{r['eta_max']:.3f} | {r['n']} |")
    typer.echo(pb.markdown(pb.summarize(orrt + rrt, by_family=False)))


@app.command("calibrate")
def calibrate(world_name: str = typer.Option("maze-default", "--world", help="The study's world."),
              queries: int = typer.Option(8, "--queries"), seeds: int = typer.Option(3, "--seeds"),
              rate_hz: float = typer.Option(2.0, "--rate-hz", help="The paper's replanning rate."),
              swarm_length_um: float = typer.Option(200.0, "--swarm-length-um"),
              c_h: float = typer.Option(1.75, "--c-h", help="ORRT*'s buffer factor (and the buffered RRT*'s)."),
              out: Path = typer.Option(Path("bench-eta"), "--out")) -> None:
    """Iteration budgets for RRT* equal to ORRT*'s CPU time per plan and to the replanning period."""
    import time

    import numpy as np
    from swarmbus_plugins.planners.geometry import Workspace
    from swarmbus_plugins.planners.ompl_backend import plan_ompl

    from swarmbus.analysis import planner_bench as pb

    world = pb.resolve_worlds([world_name])[0].load()
    sigma = c_h * swarm_length_um / 2.0
    ref_cls, ref_params = pb.build_planner(pb.parse_planner("visgraph"), c_h)
    pairs = pb.make_queries(world, sigma, queries, 7919, lambda a, b: ref_cls.plan_once(
        ref_params, world, tuple(a), tuple(b), swarm_length_um, 0))
    orrt_cls, orrt_params = pb.build_planner(pb.parse_planner("orrt_star:reuse_previous=false"), c_h)

    def orrt(s: np.ndarray, g: np.ndarray, seed: int) -> float:
        t0 = time.thread_time()
        orrt_cls.plan_once(orrt_params, world, tuple(s), tuple(g), swarm_length_um, seed)
        return time.thread_time() - t0

    orrt(*pairs[0], 0)  # the planner node keeps its world's caches from cycle to cycle: time it warm
    cpu = [orrt(s, g, seed) for s, g in pairs for seed in range(seeds)]
    t_orrt = statistics.median(cpu)
    ws = Workspace.from_world(world)
    rows = []
    for budget_name, budget in (("equal time", t_orrt), ("replanning period", 1.0 / rate_hz)):
        for buffered in (False, True):
            its, ok = [], 0
            for s, g in pairs:
                for seed in range(seeds):
                    res = plan_ompl(ws, s, g, sigma if buffered else 0.0, "RRTstar", seed, cpu_budget_s=budget)
                    its.append(res.iterations - 1)  # the last check of the condition ran no iteration
                    ok += res.success
            rows.append({"budget": budget_name, "cpu_budget_s": budget, "c_h": c_h if buffered else 0.0,
                         "iterations_median": int(statistics.median(its)), "iterations_min": min(its),
                         "iterations_max": max(its), "success": ok / len(its)})
    out.mkdir(parents=True, exist_ok=True)
    load = Path("/proc/loadavg").read_text().split()[:3] if Path("/proc/loadavg").exists() else []
    (out / "calibration.json").write_text(json.dumps({
        "world": world_name, "queries": len(pairs), "seeds": seeds, "orrt_cpu_s": cpu,
        "orrt_cpu_median_s": t_orrt, "loadavg": load, "rrt_star": rows}, indent=1))
    typer.echo(f"ORRT* cold in {world_name}: median {1000 * t_orrt:.1f} ms CPU per plan "
               f"({len(cpu)} plans, {1000 * min(cpu):.1f}-{1000 * max(cpu):.1f} ms); load average {' '.join(load)}")
    typer.echo("| RRT* budget | CPU s | c_h | iterations median (range) | success in the CPU budget |")
    typer.echo("|---|---|---|---|---|")
    for r in rows:
        typer.echo(f"| {r['budget']} | {r['cpu_budget_s']:.3f} | {r['c_h']:g} | {r['iterations_median']} "
                   f"({r['iterations_min']}-{r['iterations_max']}) | {100 * r['success']:.0f} % |")


@app.command("replay-eta")
def replay_eta(study: Path = typer.Argument(..., help="A `swarmbus compare` folder; its first profile is the "
                                                        "baseline."),
               replace: list[Path] = typer.Option(..., "--replace", help="A planner profile to replay into; "
                                                                         "repeatable."),
               baseline: str = typer.Option(None, "--baseline", help="The baseline profile's name (default: "
                                                                       "the study's first)."),
               out: Path = typer.Option(None, "--out", help="Folder of the replays (default STUDY/replays).")) -> None:
    """eta = l_replaced / l_baseline over every plan of the baseline's runs, by replaying them."""
    import numpy as np

    from swarmbus.analysis.metrics import eta_pairs
    from swarmbus.record.mcap_file import read_recording
    from swarmbus.record.replay_profile import parse_replace, replay_profile
    from swarmbus.runtime.bus import free_port
    from swarmbus.runtime.host import Host
    from swarmbus.study.runner import median_ci

    # Every finished run leaves runs/KEY.json (runs.csv appears only once the whole study is done).
    runs = [json.loads(p.read_text()) for p in sorted((study / "runs").glob("*.json"))
            if not p.name.endswith(".result.json")]
    if baseline is None and (study / "runs.csv").exists():
        with open(study / "runs.csv", newline="") as f:
            baseline = next(csv.DictReader(f), {}).get("variant")
    if baseline is None:
        raise typer.BadParameter(f"{study / 'runs.csv'} does not exist yet: name the baseline", param_hint="--baseline")
    base = baseline
    base_runs = sorted((r for r in runs if r["variant"] == base and r["exit_code"] == 0), key=lambda r: r["seed"])
    if not base_runs:
        raise typer.BadParameter(f"{study / 'runs'} holds no finished run of {base}", param_hint="STUDY")
    out = out or study / "replays"
    out.mkdir(parents=True, exist_ok=True)

    def plans(rec: object) -> list[dict]:
        return [p for m in rec.messages if m.topic == "candidates" for p in m.data["paths"]]  # type: ignore[attr-defined]

    rows = []
    for prof in replace:
        per_seed, pooled, n_base, n_ok = {}, [], 0, 0
        for r in base_runs:
            src = study / "runs" / f"{r['key']}.mcap"
            dst = out / f"{prof.stem}-seed{r['seed']}.mcap"
            if not dst.exists():  # finished replays are reused, as compare reuses finished runs
                profile, duration = replay_profile(src, [parse_replace(f"planner={prof}")], speed=0)
                part = dst.with_suffix(".part.mcap")
                res = Host(profile, duration_s=duration, record=part, port=free_port()).run()
                if res.exit_code != 0:
                    typer.echo(f"replay of {src} into {prof} failed: {res.reason}", err=True)
                    raise typer.Exit(1)
                part.rename(dst)
            a, b = read_recording(src), read_recording(dst)
            ratios = [p.ratio for p in eta_pairs(a, b)]
            mine = plans(b)
            n_base += sum(1 for p in plans(a) if p.get("success", True))
            n_ok += sum(1 for p in mine if p.get("success", True))
            if ratios:
                per_seed[int(r["seed"])] = float(np.median(ratios))
                pooled.extend(ratios)
            typer.echo(f"{prof.stem} seed {r['seed']}: {len(ratios)} pairs, eta median "
                       f"{np.median(ratios) if ratios else float('nan'):.3f}, RRT* solved "
                       f"{sum(1 for p in mine if p.get('success', True))}/{len(mine)}")
        med, lo, hi = median_ci(list(per_seed.values()))
        q = np.percentile(pooled, [5, 50, 95]) if pooled else [float("nan")] * 3
        rows.append({"profile": prof.stem, "seeds": len(per_seed), "eta_median_of_seeds": med, "ci": [lo, hi],
                     "eta_pooled_p5_p50_p95": [float(x) for x in q], "eta_pooled_min_max":
                     [min(pooled), max(pooled)] if pooled else [], "pairs": len(pooled),
                     "baseline_plans": n_base, "replaced_solved": n_ok})
    (out / "replay_eta.json").write_text(json.dumps({"study": str(study), "baseline": base, "rows": rows}, indent=1))
    typer.echo(f"| vs {base} | eta, median of seeds [95 % CI] | eta pooled: 5th-50th-95th pct (min-max) | pairs |")
    typer.echo("|---|---|---|---|")
    for r in rows:
        p5, p50, p95 = r["eta_pooled_p5_p50_p95"]
        mm = r["eta_pooled_min_max"] or [float("nan")] * 2
        typer.echo(f"| {r['profile']} | {r['eta_median_of_seeds']:.3f} [{r['ci'][0]:.3f}, {r['ci'][1]:.3f}] | "
                   f"{p5:.3f}-{p50:.3f}-{p95:.3f} ({mm[0]:.3f}-{mm[1]:.3f}) | {r['pairs']} of "
                   f"{r['baseline_plans']} |")


@app.command("moving")
def moving(cycles: int = typer.Option(20, "--cycles"), seeds: int = typer.Option(3, "--seeds"),
           targets: int = typer.Option(3, "--targets"), out: Path = typer.Option(Path("bench-moving"), "--out"),
           worlds: list[str] = typer.Option(["maze-default", "maze-easy", "maze-hard"], "--world")) -> None:
    """ORRT* against moving targets, warm start on and off."""
    from rich.console import Console
    from swarmbus_plugins.planners import bench

    console = Console(width=170)
    for reuse in (False, True):
        replans = bench.bench_moving(worlds, seeds, 1, cycles, targets, params={"reuse_previous": reuse})
        console.print(f"reuse_previous = {str(reuse).lower()}")
        console.print(bench.moving_table(bench.summarize_moving(replans)))
        bench.save_moving(replans, out / ("warm" if reuse else "cold"))


if __name__ == "__main__":
    app()
