"""``swarmbus replay RUN.mcap``: publish a recording back onto the bus, optionally into replacement nodes."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from swarmbus.cli.options import finite, port_option
from swarmbus.record.replay_profile import parse_replace, replay_profile
from swarmbus.runtime.host import Host

console = Console(stderr=True)


def replay(run: Path = typer.Argument(..., help="The recording to replay."),
           speed: float = typer.Option(1.0, "--speed", help="Times real time on the wall clock; 0 = the sim clock, "
                                                            "as fast as the nodes allow (deterministic).",
                                       callback=finite("--speed", ge=0.0)),
           replace: list[str] = typer.Option([], "--replace", help="NODE=PROFILE.toml[:NODE] or NODE=PLUGIN: run "
                                                                   "this node instead of the recorded one; repeatable."),
           topics: str = typer.Option(None, "--topics", help="Comma-separated topics to replay (default: what the "
                                                             "replacements consume, or every topic)."),
           record: Path = typer.Option(None, "--record", help="Record the replay (default with --replace: "
                                                              "RUN.replay.mcap)."),
           port: int = port_option("Loopback port of the hub (default 7447)."),
           debug: bool = typer.Option(False, "--debug", help="Show tracebacks.")) -> None:
    """Publish a recording's messages at their stamps; with --replace, recorded inputs drive other nodes."""
    from swarmbus.cli.live import monitor_for
    from swarmbus.cli.run import print_summary

    reps = [parse_replace(r) for r in replace]
    profile, duration = replay_profile(run, reps, speed, topics.split(",") if topics else None)
    if record is None and reps:
        record = run.with_suffix(".replay.mcap")
    profile.data.setdefault("record", {})["enabled"] = record is not None
    for r in reps:
        console.print(f"node {r.node!r} replaced by {r.origin} (plugin {r.table['plugin']})")
    result = Host(profile, duration_s=duration, record=record, debug=debug, console=console, port=port,
                  monitor=monitor_for(console),
                  extra_metadata={"replay_of": str(run), "replaced": ",".join(r.node for r in reps)}).run()
    print_summary(result)
    raise typer.Exit(result.exit_code)


def register(app: typer.Typer) -> None:
    app.command()(replay)
