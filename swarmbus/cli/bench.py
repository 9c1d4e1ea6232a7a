"""``swarmbus bench``: benchmarks; ``swarmbus bench planners`` compares planners against the exact optimum."""

from __future__ import annotations

from pathlib import Path

import typer

bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (planners).")


@bench_app.command("planners")
def planners(
    world: list[str] = typer.Option(["maze-default", "maze-easy", "maze-hard"], "--world",
                                    help="Mazes: builtin names or TOML files (repeatable)."),
    seeds: int = typer.Option(3, "--seeds", min=1, help="Seeds per query."),
    queries: int = typer.Option(3, "--queries", min=1, help="Start-goal pairs per maze."),
    swarm_length_um: float = typer.Option(200.0, "--swarm-length-um", min=0.0, help="Swarm length l_s in um."),
    c_h: float = typer.Option(1.75, "--c-h", min=0.0, help="Buffer factor c_h (eq. 1) for every planner."),
    budget: list[float] = typer.Option([0.05, 0.1, 0.25], "--budget", help="OMPL wall-clock budgets in s."),
    out: Path = typer.Option(Path("bench-planners"), "--out", help="Directory for CSV, JSON and the plot."),
) -> None:
    """Run mazes x queries x seeds x planners; print a table, eta = l_RRT* / l_ORRT*, and save a plot."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    from swarmbus_plugins.planners import bench

    console = Console(width=max(Console().width, 150))
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("planning", total=None)

        def report(done: int, total: int, label: str) -> None:
            bar.update(task, completed=done, total=total, description=label[:48].ljust(48))

        runs = bench.bench_planners(world, seeds, queries, swarm_length_um, c_h, budget, progress=report)
    console.print(bench.table(bench.summarize(runs)))
    for row in bench.eta(runs):
        console.print(f"eta = l_RRT*/l_ORRT* ({row['planner']}, {row['budget']}): median {row['eta_median']:.3f}, "
                      f"range {row['eta_min']:.3f}-{row['eta_max']:.3f} over {row['n']} (paper: 1.24-2.42)")
    paths = bench.save(runs, out)
    console.print(f"wrote {paths['runs']}, {paths['summary']} and {paths['plot']}")


def register(app: typer.Typer) -> None:
    app.add_typer(bench_app, name="bench")
