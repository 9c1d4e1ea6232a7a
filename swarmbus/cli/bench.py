"""``swarmbus bench planners``: any installed planners against the exact optimum, by world family, written as
OMPL benchmark logs (the machinery is :mod:`swarmbus.analysis.planner_bench`)."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import typer

from swarmbus.cli.options import finite

bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks (planners).")

DEFAULT_PLANNERS = ["orrt_star", "rrt_star", "ompl:BITstar", "visgraph"]


@bench_app.command("planners")
def planners(
    planner: list[str] = typer.Option(DEFAULT_PLANNERS, "--planner",
                                      help="A planner: NAME, NAME:KEY=VALUE,... or ompl:PLANNER (repeatable); "
                                           "any installed planner plugin with plan_once."),
    worlds: list[str] = typer.Option(["builtin", "corpus"], "--worlds",
                                     help="builtin (the hand-made mazes), corpus (the fixed-seed generated "
                                          "worlds), gen:KIND:SEED, a registered world name or a world file "
                                          "(repeatable)."),
    seeds: int = typer.Option(2, "--seeds", min=1, help="Seeds per query and planner."),
    queries: int = typer.Option(3, "--queries", min=1, help="Start-goal pairs per world."),
    swarm_length_um: float = typer.Option(200.0, "--swarm-length-um", help="Swarm length l_s in um.",
                                          callback=finite("--swarm-length-um", ge=0.0)),
    c_h: float = typer.Option(1.75, "--c-h", callback=finite("--c-h", ge=0.0),
                              help="Buffer factor c_h (eq. 1) for every planner that has one, unless its spec "
                                   "sets c_h."),
    reference: str = typer.Option("visgraph", "--reference", help="The planner whose path is the optimum."),
    out: Path = typer.Option(Path("bench-planners"), "--out",
                             help="Folder for runs.csv, summary.json, summary.md and ompl/<world>.log."),
    database: Path | None = typer.Option(None, "--database",
                                         help="Also read the OMPL logs into this SQLite database (OMPL's "
                                              "ompl_benchmark_statistics; Planner Arena opens it)."),
) -> None:
    """Worlds x queries x seeds x planners, cold and warm, against the exact optimum; prints the table by
    world family and writes OMPL benchmark logs (``ompl_benchmark_statistics -d planners.db OUT/ompl/*.log``
    makes the database Planner Arena opens)."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    from rich.table import Table

    from swarmbus.analysis import ompl_log, planner_bench

    specs = [planner_bench.parse_planner(p) for p in planner]
    cases = planner_bench.resolve_worlds(worlds)
    console = Console(width=max(Console().width, 150))
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task("choosing queries", total=None)

        def report(done: int, total: int, label: str) -> None:
            bar.update(task, completed=done, total=total, description=label[:48].ljust(48))

        runs = planner_bench.bench_planners(cases, specs, seeds=seeds, queries=queries,
                                            swarm_length_um=swarm_length_um, c_h=c_h, reference=reference,
                                            progress=report)
    rows = planner_bench.summarize(runs)
    table = Table(title=f"Planners by world family (ratio = length / {reference} optimum; buffer "
                        f"{c_h * swarm_length_um / 2:g} um)")
    for col in ("family", "planner", "runs", "success", "ratio med", "ratio worst", "cold med", "cold worst",
                "cold cpu med", "cold cpu worst", "warm med", "warm worst", "buffer kept", "crashed"):
        table.add_column(col, justify="left" if col in ("family", "planner") else "right")
    for r in rows:
        table.add_row(r["family"], r["planner"], str(r["runs"]), f"{100 * r['success']:.0f} %",
                      f"{r['ratio_median']:.4f}", f"{r['ratio_worst']:.4f}", f"{1000 * r['cold_median_s']:.0f} ms",
                      f"{1000 * r['cold_max_s']:.0f} ms", f"{1000 * r['cpu_median_s']:.0f} ms",
                      f"{1000 * r['cpu_max_s']:.0f} ms", f"{1000 * r['warm_median_s']:.0f} ms",
                      f"{1000 * r['warm_max_s']:.0f} ms", f"{100 * r['buffer_kept']:.0f} %", str(r["crashed"]))
    console.print(table)
    for r in runs:
        if r.crashed:
            console.print(f"[red]{r.planner} crashed[/red] on {r.world} q{r.query} s{r.seed}: {r.reason}")
    out.mkdir(parents=True, exist_ok=True)
    with (out / "runs.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=[f.name for f in dataclasses.fields(planner_bench.Run)])
        writer.writeheader()
        writer.writerows(dataclasses.asdict(r) for r in runs)
    (out / "summary.json").write_text(json.dumps({"summary": rows, "by_planner": planner_bench.summarize(
        runs, by_family=False)}, indent=1))
    (out / "summary.md").write_text(planner_bench.markdown(rows) + "\n")
    settings = {s.label: ",".join(f"{k}={v}" for k, v in s.params.items()) for s in specs}
    logs = ompl_log.write_logs(runs, out / "ompl", settings)
    console.print(f"wrote {out}/runs.csv, summary.json, summary.md and {len(logs)} OMPL logs in {out}/ompl")
    if database is None:
        console.print(f"a Planner Arena database: ompl_benchmark_statistics -d {out}/planners.db {out}/ompl/*.log")
        return
    import contextlib
    import io

    from ompl.tools import computeViews, readBenchmarkLog

    database.unlink(missing_ok=True)
    with contextlib.redirect_stdout(io.StringIO()):  # it names every file and planner it parses
        readBenchmarkLog(str(database), [str(p) for p in logs], False)
        computeViews(str(database), False)
    console.print(f"wrote {database} (OMPL's benchmark database; Planner Arena opens it)")


def register(app: typer.Typer) -> None:
    app.add_typer(bench_app, name="bench")
