#!/usr/bin/env python
"""Planner benchmarks beyond the standard table of ``swarmbus bench planners`` (which this script also runs):

    nice -n 10 .venv/bin/python tools/bench_planners.py table --out bench-planners      # = swarmbus bench planners
    nice -n 10 .venv/bin/python tools/bench_planners.py eta --rate-hz 2 --out bench-eta  # Fig. 6 eta at matched budgets
    nice -n 10 .venv/bin/python tools/bench_planners.py moving --cycles 20 --seeds 3    # warm start vs cold, live

``eta``: ORRT* cold on the worlds, then OMPL's RRT* with a wall-clock budget equal to ORRT*'s median plan
time and with the paper's replanning period (1 / rate), each with the buffer (c_h = 1.75) and without (c_h =
0, the paper's basic RRT*); eta = l_RRT* / l_ORRT* per query and seed, by world family.
``moving``: ORRT* replanning against moving targets through the planner node, with and without warm start
(``reuse_previous``): length ratio to the optimum, plan times, and the replanning rate the CPU time allows.
"""

from __future__ import annotations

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
    t_match = statistics.median(r.time_s for r in orrt)
    budgets = {"equal time": t_match, "replanning period": 1.0 / rate_hz}
    specs = [pb.parse_planner(f"rrt_star:c_h={c_h},time_budget_s={b:.4f}") for b in budgets.values()
             for c_h in (1.75, 0.0)]
    rrt = pb.bench_planners(cases, specs, **kw)
    rows = pb.eta(orrt + rrt)
    out.mkdir(parents=True, exist_ok=True)
    (out / "eta.json").write_text(json.dumps({"budgets_s": budgets, "eta": rows,
                                              "summary": pb.summarize(orrt + rrt)}, indent=1))
    typer.echo(f"ORRT* median plan time {1000 * t_match:.0f} ms; budgets {budgets}")
    typer.echo("| family | RRT* | eta median | eta range | n |\n|---|---|---|---|---|")
    for r in sorted(rows, key=lambda r: (r["family"] != "all", r["family"], r["planner"])):
        typer.echo(f"| {r['family']} | {r['planner']} | {r['eta_median']:.3f} | {r['eta_min']:.3f}-"
                   f"{r['eta_max']:.3f} | {r['n']} |")
    typer.echo(pb.markdown(pb.summarize(orrt + rrt, by_family=False)))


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
