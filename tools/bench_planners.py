#!/usr/bin/env python
"""Planner benchmark: the standard table (mazes x queries x seeds x planners against the exact optimum, as
`swarmbus bench planners`) and ORRT* replanning against moving targets (cold and warm plan times).

    .venv/bin/python tools/bench_planners.py --seeds 3 --queries 3 --out bench-planners
    .venv/bin/python tools/bench_planners.py --no-standard --moving-cycles 20 --moving-seeds 3
    .venv/bin/python tools/bench_planners.py --orrt-only --moving-cycles 0
"""

from __future__ import annotations

from pathlib import Path

import typer


def main(
    world: list[str] = typer.Option(["maze-default", "maze-easy", "maze-hard"], "--world",
                                    help="Mazes: builtin names or TOML files (repeatable)."),
    seeds: int = typer.Option(3, "--seeds", min=1, help="Seeds per query."),
    queries: int = typer.Option(3, "--queries", min=1, help="Start-goal pairs per maze."),
    swarm_length_um: float = typer.Option(200.0, "--swarm-length-um", min=0.0, help="Swarm length l_s in um."),
    c_h: float = typer.Option(1.75, "--c-h", min=0.0, help="Buffer factor c_h (eq. 1) for every planner."),
    budget: list[float] = typer.Option([0.05, 0.1, 0.25], "--budget", help="OMPL wall-clock budgets in s."),
    standard: bool = typer.Option(True, "--standard/--no-standard", help="Run the standard table."),
    orrt_only: bool = typer.Option(False, "--orrt-only", help="Standard table: ORRT* and the reference only."),
    moving_cycles: int = typer.Option(20, "--moving-cycles", min=0,
                                      help="Cycles of the moving-target sequence (0: skip it)."),
    moving_seeds: int = typer.Option(3, "--moving-seeds", min=1, help="Seeds of the moving-target sequence."),
    moving_targets: int = typer.Option(3, "--moving-targets", min=1, help="Targets replanned every cycle."),
    out: Path = typer.Option(Path("bench-planners"), "--out", help="Directory for CSV, JSON and the plot."),
) -> None:
    """Print the standard planner table with eta, and the moving-target replanning table; save both."""
    from rich.console import Console
    from swarmbus_plugins.planners import bench

    console = Console(width=max(Console().width, 170))
    if standard:
        configs = bench.default_configs(budget, c_h)
        if orrt_only:
            configs = [c for c in configs if c.label in ("orrt_star", "visgraph")]
        runs = bench.bench_planners(world, seeds, queries, swarm_length_um, c_h, budget, configs)
        console.print(bench.table(bench.summarize(runs)))
        for row in bench.eta(runs):
            console.print(f"eta = l_RRT*/l_ORRT* ({row['planner']}, {row['budget']}): median "
                          f"{row['eta_median']:.3f}, range {row['eta_min']:.3f}-{row['eta_max']:.3f} over {row['n']} "
                          "(paper: 1.24-2.42)")
        paths = bench.save(runs, out)
        console.print(f"wrote {paths['runs']}, {paths['summary']} and {paths['plot']}")
    if moving_cycles:
        replans = bench.bench_moving(world, moving_seeds, 1, moving_cycles, moving_targets,
                                     swarm_length_um=swarm_length_um, params={"c_h": c_h})
        console.print(bench.moving_table(bench.summarize_moving(replans)))
        paths = bench.save_moving(replans, out)
        console.print(f"wrote {paths['runs']} and {paths['summary']}")


if __name__ == "__main__":
    typer.run(main)
