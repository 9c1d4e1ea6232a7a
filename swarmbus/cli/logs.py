"""``swarmbus logs`` prints what a run's nodes wrote: their log lines and, after a crash, the traceback."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from swarmbus.contract.errors import SwarmbusError


def log_dir_of(run: Path) -> Path:
    """A run's log folder: given itself, or next to its recording (``RUN.mcap`` -> ``RUN.logs``)."""
    if run.is_file() and run.suffix != ".log":
        from swarmbus.record.mcap_file import MAGIC, not_mcap_error

        with open(run, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise not_mcap_error(run)
    folder = run if run.is_dir() else run.with_suffix(".logs")
    if not folder.is_dir():
        raise SwarmbusError(f"{run}: no node logs at {folder}; `swarmbus up` writes them next to the recording "
                            f"as RUN.logs/NODE.log.")
    return folder


def logs(run: Path = typer.Argument(..., help="A recording (RUN.mcap) or its RUN.logs folder."),
         node: list[str] = typer.Option([], "--node", "-n", help="Only these nodes (repeatable)."),
         tail: int = typer.Option(0, "--tail", min=0, help="Only the last N lines of each log (0: all).")) -> None:
    """Print the logs of a run's nodes, one section per node."""
    folder = log_dir_of(run)
    files = sorted(folder.glob("*.log"))
    known = [f.stem for f in files]
    missing = [n for n in node if n not in known]
    if missing:
        raise SwarmbusError(f"{folder}: no log for node(s) {', '.join(missing)}; nodes with logs: {', '.join(known)}.")
    console = Console(highlight=False)
    for f in files:
        if node and f.stem not in node:
            continue
        lines = f.read_text(errors="replace").splitlines()
        shown = lines[-tail:] if tail else lines
        console.rule(f"[bold]{f.stem}[/bold] ({len(lines)} lines)")
        for line in shown:
            console.out(line)


def register(app: typer.Typer) -> None:
    app.command()(logs)
