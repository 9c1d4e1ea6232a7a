"""``swarmbus record recover`` rescues what a killed recorder wrote; ``record info`` summarises a file."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from swarmbus.record.mcap_file import read_recording, salvage_into

record_app = typer.Typer(help="Work with MCAP recordings.", no_args_is_help=True)


@record_app.command("recover")
def recover_cmd(src: Path = typer.Argument(..., help="A recording that may be truncated."),
                out: Path = typer.Option(None, "-o", "--out", help="Where to write (default SRC.recovered.mcap).")) -> None:
    """Copy every readable message of a truncated or damaged recording into a valid MCAP file.

    Damaged chunks are skipped and reading goes on after them; the output never replaces the input.
    """
    dst = out or src.with_suffix(".recovered.mcap")
    result = salvage_into(src, dst)
    state = "was truncated" if result.truncated else "was complete"
    Console(stderr=True).print(f"{src} {state}; {result.messages} messages written to {dst}; lost: "
                               f"{result.describe()}.", highlight=False)


@record_app.command("info")
def info_cmd(path: Path = typer.Argument(..., help="A recording."),
             as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON.")) -> None:
    """Topics, message counts, time span and metadata of a recording."""
    rec = read_recording(path, decode=False)
    counts = Counter(m.topic for m in rec.messages)
    if as_json:
        from swarmbus.cli import print_json

        print_json({"path": str(path), "truncated": rec.truncated, "topics": [
            {"topic": t, "schema": rec.schemas.get(t), "messages": counts[t],
             "first_s": rec.topic(t)[0].stamp_ns / 1e9, "last_s": rec.topic(t)[-1].stamp_ns / 1e9}
            for t in sorted(counts)], "metadata": rec.metadata})
        return
    console = Console()
    table = Table(title=f"{path}{' (truncated)' if rec.truncated else ''}")
    damage = rec.salvage.describe()
    for col in ("topic", "schema", "messages", "first s", "last s"):
        table.add_column(col)
    for topic in sorted(counts):
        msgs = rec.topic(topic)
        table.add_row(topic, rec.schemas.get(topic, "?"), str(counts[topic]), f"{msgs[0].stamp_ns / 1e9:.2f}",
                      f"{msgs[-1].stamp_ns / 1e9:.2f}")
    console.print(table)
    if damage != "nothing lost":
        console.print(f"[yellow]damage[/yellow]: {damage}; `swarmbus record recover {path}` writes what is readable "
                      f"into a new file.", highlight=False)
    for name, data in rec.metadata.items():
        console.print(f"[bold]{name}[/bold]: " + ", ".join(f"{k}={v[:80]}" for k, v in data.items()))


def register(app: typer.Typer) -> None:
    app.add_typer(record_app, name="record")
