"""``swarmbus compare`` (profiles over seeds) and ``swarmbus sweep`` (a parameter grid over seeds)."""

from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from swarmbus.cli.options import finite
from swarmbus.config.checks import check_profile
from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError
from swarmbus.study.runner import (
    HEADLINE,
    StudyResult,
    SummaryRow,
    Variant,
    cell,
    compare_variants,
    failure_line,
    fmt,
    fmt_p,
    run_study,
    sweep_variants,
    write_report,
)

console = Console(width=None if Console().is_terminal else 170)


def check_variants(variants: list[Variant]) -> None:
    """Refuse, before any run, a variant whose profile ``swarmbus check`` would refuse (world, plugin checks,
    record path), naming the variant; the keys themselves are checked again when the runs are planned."""
    for v in variants:
        try:
            check_profile(load_profile(v.profile, v.overrides))
        except SwarmbusError as exc:
            what = f"variant {v.label!r}: " if v.overrides else ""
            raise SwarmbusError(f"{what}{exc}") from None


def check_vary(items: list[str]) -> None:
    """A ``--vary KEY=START:STOP:STEP`` range of finite numbers (NaN would make the grid's size undefined)."""
    for text in items:
        spec = text.partition("=")[2]
        if spec.count(":") != 2:
            continue
        try:
            numbers = [float(part) for part in spec.split(":")]
        except ValueError:
            continue  # the runner names what is wrong
        if not all(math.isfinite(n) for n in numbers):
            raise SwarmbusError(f"--vary {text!r}: START, STOP and STEP must be finite numbers "
                                f"(NaN and infinity are refused).")


def _run(variants: list[Variant], seeds: int, first_seed: int, jobs: int, out: Path, duration: float | None,
         cluster: str | None, fresh: bool, keep_frames: bool) -> StudyResult:
    if seeds < 1:
        raise SwarmbusError(f"--seeds {seeds}: give at least one seed.")
    check_variants(variants)
    seed_list = list(range(first_seed, first_seed + seeds))
    columns = (TextColumn("[bold]runs[/bold]"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[last]}"),
               TimeElapsedColumn(), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task("runs", total=len(variants) * seeds, last="")

        def progress(done: int, total: int, row: dict[str, Any] | None) -> None:
            last = ""
            if row is not None:
                ok = "[green]ok[/green]" if row.get("exit_code") == 0 else "[red]failed[/red]"
                last = f"{escape(row['variant'])} seed {row['seed']} {ok} ({row.get('wall_s', 0):.1f} s)"
            bar.update(task, completed=done, total=total, last=last)

        result = run_study(variants, seed_list, out, jobs=jobs, duration_s=duration, cluster=cluster, fresh=fresh,
                           keep_topics=keep_frames, progress=progress)
    return result


def _print(result: StudyResult, summary: list[SummaryRow], transpose: bool) -> None:
    labels = [v.label for v in result.variants]
    base = labels[0]
    if not transpose:
        table = Table(title=f"{' vs '.join(labels)}: median [95 % CI] over {len(result.seeds)} seeds (n where "
                            f"fewer runs have the metric); Δ = paired median difference, p = Wilcoxon, vs {base}",
                      header_style="bold")
        table.add_column("metric")
        table.add_column("unit")
        for lab in labels:
            table.add_column(lab, justify="right")
        for lab in labels[1:]:
            table.add_column(f"Δ {lab}", justify="right")
            table.add_column("p", justify="right")
        n_seeds = len(result.seeds)
        for row in summary:
            if row.key.startswith("latency_") and row.key.count("_to_"):
                continue  # the per-hop latencies are in report.md
            cells = [row.label, row.unit, *(cell(row.stats[lab]).replace(f" (n={n_seeds})", "") for lab in labels)]
            for lab in labels[1:]:
                cells += [fmt(row.tests[lab].median_diff), fmt_p(row.tests[lab].p)]
            table.add_row(*cells)
    else:
        rows = [r for r in summary if r.key in HEADLINE]
        table = Table(title="sweep: median [95 % CI] over seeds", header_style="bold")
        table.add_column("setting")
        for r in rows:
            table.add_column(f"{r.key}" + (f" ({r.unit})" if r.unit else ""), justify="right")
        for lab in labels:
            table.add_row(lab, *(cell(r.stats[lab]).replace(" (n=", "\n(n=") for r in rows))
    console.print(table)
    failed = [r for r in result.rows if r.get("exit_code") != 0]
    for r in failed:
        console.print(f"[red]failed[/red]: {escape(r['variant'])} seed {r['seed']}: {escape(failure_line(r))}")


def _command() -> str:
    return "swarmbus " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def compare(profiles: list[Path] = typer.Argument(..., help="Two or more profiles; the first is the baseline."),
            seeds: int = typer.Option(10, "--seeds", min=1, help="Number of seeds; every profile runs with the same ones."),
            first_seed: int = typer.Option(1, "--first-seed", min=0, help="The first seed (seeds are consecutive)."),
            jobs: int = typer.Option(2, "--jobs", "-j", min=1, help="Runs at a time on this machine."),
            out: Path = typer.Option(Path("study"), "--out", help="Folder for report.md, runs.csv, figures, runs."),
            duration: float = typer.Option(None, "--duration", help="Simulated seconds per run (default: the "
                                                                    "profile's [clock] duration_s).",
                                           callback=finite("--duration (seconds)", gt=0.0)),
            cluster: str = typer.Option(None, "--cluster", help="Address of a Dask scheduler to run the tasks on."),
            fresh: bool = typer.Option(False, "--fresh", help="Run everything again instead of reusing finished runs."),
            keep_frames: bool = typer.Option(False, "--keep-frames", help="Keep camera frames in the recordings."),
            as_json: bool = typer.Option(False, "--json", help="Print the statistics as JSON instead of a table.")
            ) -> None:
    """Run profiles over the same seeds under the sim clock and compare them with paired statistics."""
    if len(profiles) < 2:
        raise SwarmbusError("compare needs at least two profiles (the first is the baseline); for one profile "
                            "use `swarmbus sweep`.")
    result = _run(compare_variants(profiles), seeds, first_seed, jobs, out, duration, cluster, fresh, keep_frames)
    summary, md = write_report(result, _command())
    if as_json:
        print_study_json(result, summary, md)
    else:
        _print(result, summary, transpose=False)
        console.print(f"report: {md}; per-run metrics: {out / 'runs.csv'} ({result.reused} runs reused, "
                      f"{result.wall_s:.1f} s)")
    if any(r.get("exit_code") != 0 for r in result.rows):
        raise typer.Exit(1)


def sweep(profile: Path = typer.Argument(..., help="The profile whose parameters are varied."),
          vary: list[str] = typer.Option(..., "--vary", help="dotted.key=START:STOP:STEP or dotted.key=A,B,C; "
                                                             "repeat for a grid."),
          seeds: int = typer.Option(5, "--seeds", min=1, help="Number of seeds per grid point."),
          first_seed: int = typer.Option(1, "--first-seed", min=0, help="The first seed."),
          jobs: int = typer.Option(2, "--jobs", "-j", min=1, help="Runs at a time on this machine."),
          out: Path = typer.Option(Path("sweep"), "--out", help="Folder for report.md, runs.csv and figures."),
          duration: float = typer.Option(None, "--duration", help="Simulated seconds per run.",
                                         callback=finite("--duration (seconds)", gt=0.0)),
          cluster: str = typer.Option(None, "--cluster", help="Address of a Dask scheduler to run the tasks on."),
          fresh: bool = typer.Option(False, "--fresh", help="Run everything again."),
          keep_frames: bool = typer.Option(False, "--keep-frames", help="Keep camera frames in the recordings."),
          as_json: bool = typer.Option(False, "--json", help="Print the statistics as JSON instead of a table.")
          ) -> None:
    """Run a grid of parameter values over seeds and plot every metric against every varied parameter."""
    check_vary(vary)
    variants, keys = sweep_variants(profile, vary)
    result = _run(variants, seeds, first_seed, jobs, out, duration, cluster, fresh, keep_frames)
    summary, md = write_report(result, _command(), sweep_params=keys)
    if as_json:
        print_study_json(result, summary, md)
    else:
        _print(result, summary, transpose=True)
        console.print(f"report: {md}; per-run metrics: {out / 'runs.csv'}")
    if any(r.get("exit_code") != 0 for r in result.rows):
        raise typer.Exit(1)


def print_study_json(result: StudyResult, summary: list[SummaryRow], md: Path) -> None:
    """What ``--json`` of compare and sweep prints: per metric and variant the median, its 95 % interval and n,
    and every variant against the first (paired median difference, Wilcoxon p); then the failed runs."""
    from swarmbus.cli import print_json

    print_json({
        "variants": [{"label": v.label, "profile": str(v.profile), "settings": v.settings} for v in result.variants],
        "seeds": result.seeds, "report": str(md), "runs_csv": str(result.out / "runs.csv"),
        "reused": result.reused, "wall_s": result.wall_s,
        "metrics": [{"key": r.key, "label": r.label, "unit": r.unit,
                     "stats": {lab: {"median": med, "ci_low": lo, "ci_high": hi, "n": n}
                               for lab, (med, lo, hi, n) in r.stats.items()},
                     "vs_baseline": {lab: {"n": t.n, "median_diff": t.median_diff, "p": t.p}
                                     for lab, t in r.tests.items()}} for r in summary],
        "failed": [{"variant": r["variant"], "seed": r["seed"], "reason": failure_line(r)}
                   for r in result.rows if r.get("exit_code") != 0]})


def register(app: typer.Typer) -> None:
    app.command()(compare)
    app.command()(sweep)
