"""``swarmbus bench``: benchmarks; ``swarmbus bench planners`` compares planners against the exact optimum."""

from __future__ import annotations

from pathlib import Path

import typer

from swarmbus.cli.options import finite

#: Every --budget must be a finite number of seconds > 0.
_BUDGETS_POSITIVE = finite("--budget (seconds)", gt=0.0)

bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (planners).")


@bench_app.command("planners")
def planners(
    world: list[str] = typer.Option(["maze-default", "maze-easy", "maze-hard"], "--world",
                                    help="Mazes: builtin names or TOML files (repeatable)."),
    seeds: int = typer.Option(3, "--seeds", min=1, help="Seeds per query."),
    queries: int = typer.Option(3, "--queries", min=1, help="Start-goal pairs per maze."),
    swarm_length_um: float = typer.Option(200.0, "--swarm-length-um", help="Swarm length l_s in um.",
                                          callback=finite("--swarm-length-um", ge=0.0)),
    c_h: float = typer.Option(1.75, "--c-h", help="Buffer factor c_h (eq. 1) for every planner.",
                              callback=finite("--c-h", ge=0.0)),
    budget: list[float] = typer.Option([0.05, 0.1, 0.25], "--budget", help="OMPL wall-clock budgets in s.",
                                       callback=_BUDGETS_POSITIVE),
    standard: bool = typer.Option(True, "--standard/--no-standard", help="Run the standard table."),
    orrt_only: bool = typer.Option(False, "--orrt-only", help="Standard table: ORRT* and the reference only."),
    moving_cycles: int = typer.Option(20, "--moving-cycles", min=0,
                                      help="Cycles of the moving-target sequence (0: skip it)."),
    moving_seeds: int = typer.Option(3, "--moving-seeds", min=1, help="Seeds of the moving-target sequence."),
    moving_targets: int = typer.Option(3, "--moving-targets", min=1, help="Targets replanned every cycle."),
    out: Path = typer.Option(Path("bench-planners"), "--out", help="Directory for CSV, JSON and the plot."),
) -> None:
    """Mazes x queries x seeds x planners against the exact optimum (with eta = l_RRT* / l_ORRT*), and ORRT*
    replanning against moving targets (cold and warm plan times); print both tables and save them."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    from swarmbus_plugins.planners import bench

    console = Console(width=max(Console().width, 170))
    if standard:
        configs = bench.default_configs(budget, c_h)
        if orrt_only:
            configs = [c for c in configs if c.label in ("orrt_star", "visgraph")]
        with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                      console=console, transient=True) as bar:
            task = bar.add_task("planning", total=None)

            def report(done: int, total: int, label: str) -> None:
                bar.update(task, completed=done, total=total, description=label[:48].ljust(48))

            runs = bench.bench_planners(world, seeds, queries, swarm_length_um, c_h, budget, configs,
                                        progress=report)
        console.print(bench.table(bench.summarize(runs)))
        for row in bench.eta(runs):
            console.print(f"eta = l_RRT*/l_ORRT* ({row['planner']}, {row['budget']}): median "
                          f"{row['eta_median']:.3f}, range {row['eta_min']:.3f}-{row['eta_max']:.3f} over "
                          f"{row['n']} (paper: 1.24-2.42)")
        paths = bench.save(runs, out)
        console.print(f"wrote {paths['runs']}, {paths['summary']} and {paths['plot']}")
    if moving_cycles:
        replans = bench.bench_moving(world, moving_seeds, 1, moving_cycles, moving_targets,
                                     swarm_length_um=swarm_length_um, params={"c_h": c_h})
        console.print(bench.moving_table(bench.summarize_moving(replans)))
        paths = bench.save_moving(replans, out)
        console.print(f"wrote {paths['runs']} and {paths['summary']}")


def register(app: typer.Typer) -> None:
    app.add_typer(bench_app, name="bench")
