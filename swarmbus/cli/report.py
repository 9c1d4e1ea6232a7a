"""``swarmbus report RUN.mcap``: the metrics of a recorded run as a table, and its figures as PNG files."""

from __future__ import annotations

import csv
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from swarmbus.analysis.metrics import METRIC_TOPICS, ReferenceOptions, RunMetrics, metrics_of
from swarmbus.cli.options import finite
from swarmbus.contract.errors import SwarmbusError


def metrics_table(metrics: RunMetrics, title: str = "") -> Table:
    """The metrics grouped as rows: group, metric, value, unit."""
    table = Table(title=title or None, show_header=True, header_style="bold")
    table.add_column("group")
    table.add_column("metric")
    table.add_column("value", justify="right")
    table.add_column("unit")
    last = None
    for m in metrics.metrics.values():
        table.add_row(m.group if m.group != last else "", m.label, format_value(m.value), m.unit)
        last = m.group
    return table


def format_value(value: float | None) -> str:
    """Four significant digits; '—' for a value that does not exist (a target never tracked)."""
    if value is None:
        return "—"
    if float(value).is_integer() and abs(value) < 1e6:
        return str(int(value))
    return f"{value:.4g}"


def write_figures(rec, metrics: RunMetrics, out: Path, stem: str) -> list[Path]:  # type: ignore[no-untyped-def]
    """The run's trajectory, distance-error and speed figures into ``out``."""
    from swarmbus.analysis import figures

    made = [figures.trajectory_figure(rec, metrics, out / f"{stem}-trajectory.png", title=stem)]
    made.append(figures.error_figure(metrics, out / f"{stem}-error.png", title=f"{stem}: distance errors"))
    made.append(figures.series_figure([metrics], "speed_um_s", out / f"{stem}-speed.png", "speed (um/s)",
                                      title=f"{stem}: swarm speed"))
    return [p for p in made if p is not None]


def report(run: Path = typer.Argument(..., help="A recording (MCAP) of a run; a truncated one is read as far as it goes."),
           out: Path = typer.Option(None, "--out", help="Folder for the PNG figures and metrics CSV (default: beside the run)."),
           no_figures: bool = typer.Option(False, "--no-figures", help="Print the table only."),
           speed_window: float = typer.Option(1.0, "--speed-window", help="Window of the speed estimate (s).",
                                              callback=finite("--speed-window (seconds)", gt=0.0)),
           eta_baseline: str = typer.Option(None, "--eta-baseline",
                                            help="For a run with several planners: the planner (as recorded in "
                                                 "its paths) the others' path lengths are divided by (eta)."),
           reference_speed: float = typer.Option(
               None, "--reference-speed", callback=finite("--reference-speed (um/s)", ge=0.0),
               help="Speed (um/s) of the report's reference point M_d along the selected paths for the "
                    "reference-point error; default: the M_d the controller recorded (reference-point reading), "
                    "else the run's mean swarm speed."),
           reference_max_lag: float = typer.Option(
               100.0, "--reference-max-lag", callback=finite("--reference-max-lag (um)", ge=0.0),
               help="The report's M_d waits while it leads the swarm by this much along the path (um; 0: never)."),
           as_json: bool = typer.Option(False, "--json", help="Print the metrics as JSON (figures are still written).")
           ) -> None:
    """Metrics of a run from its recorded messages: path following, planning, targets, collisions, latency."""
    console = Console(quiet=as_json)  # with --json, stdout holds the JSON document alone
    rec, metrics = metrics_of(str(run), speed_window, eta_baseline,
                              ReferenceOptions(reference_speed, reference_max_lag))
    if not rec.messages:
        raise SwarmbusError(f"{run}: the recording holds no readable message of the topics a report reads "
                            f"({', '.join(sorted(METRIC_TOPICS))}), so there is nothing to report.")
    console.print(metrics_table(metrics, title=f"{run}{' (truncated)' if rec.truncated else ''}"))
    if rec.salvage.describe() != "nothing lost":
        console.print(f"[yellow]damaged recording[/yellow]: {escape(rec.salvage.describe())}", highlight=False)
    if rec.invalid:
        console.print("[yellow]skipped messages that are not valid for their topic[/yellow]: "
                      + ", ".join(f"{t} {n}" for t, n in sorted(rec.invalid.items())), highlight=False)

    for problem in metrics.problems:
        console.print(f"[yellow]not reported[/yellow]: {escape(problem)}", highlight=False)
    if no_figures:
        if as_json:
            print_report_json(run, rec.truncated, metrics, [])
        return
    out = out or run.parent
    out.mkdir(parents=True, exist_ok=True)
    made = write_figures(rec, metrics, out, run.stem)
    with open(out / f"{run.stem}-metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["key", "label", "value", "unit"])
        for m in metrics.metrics.values():
            w.writerow([m.key, m.label, "" if m.value is None else m.value, m.unit])
    if metrics.plans:
        with open(out / f"{run.stem}-plans.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(metrics.plans[0]))
            w.writeheader()
            w.writerows(metrics.plans)
    console.print("figures: " + ", ".join(str(p) for p in made))
    if as_json:
        print_report_json(run, rec.truncated, metrics, made)


def print_report_json(run: Path, truncated: bool, metrics: RunMetrics, figures: list[Path]) -> None:
    """What ``swarmbus report --json`` prints: every metric by key, the problems and the figures written."""
    from swarmbus.cli import print_json

    print_json({"run": str(run), "truncated": truncated,
                "metrics": {m.key: {"label": m.label, "value": m.value, "unit": m.unit, "group": m.group}
                            for m in metrics.metrics.values()},
                "problems": metrics.problems, "figures": [str(p) for p in figures]})


def register(app: typer.Typer) -> None:
    app.command()(report)
