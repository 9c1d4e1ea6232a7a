"""``swarmbus up`` runs a profile; ``swarmbus check`` validates one without running it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from swarmbus.cli.options import finite, port_option
from swarmbus.config.checks import CheckResult, check_profile
from swarmbus.config.profile import Profile, load_profile
from swarmbus.config.zenoh import host_hub_settings, local_endpoint
from swarmbus.contract.errors import SwarmbusError
from swarmbus.runtime.bus import make_config
from swarmbus.runtime.host import Host, RunResult

console = Console(stderr=True)


def up(profile: Path = typer.Argument(..., help="The profile TOML to run."),
       host: str = typer.Option(None, "--host", help="Run only this host's nodes ([hosts.NAME])."),
       duration: float = typer.Option(None, "--duration", help="Stop after S seconds of the profile's clock.",
                                      callback=finite("--duration (seconds)", gt=0.0)),
       record: Path = typer.Option(None, "--record", help="Write the MCAP recording here."),
       port: int = port_option("Loopback port of this host's hub (default 7447)."),
       debug: bool = typer.Option(False, "--debug", help="Show tracebacks.")) -> None:
    """Run the nodes of a profile, each in its own process, until the duration is over or Ctrl-C."""
    from swarmbus.cli import STARTED, state
    from swarmbus.cli.live import monitor_for
    from swarmbus.rig.doctor import preflight

    prof = load_profile(profile)
    verify(prof, host, record, port)

    def before_nodes(settings: dict[str, Any], session: Any, should_stop: Callable[[], bool]) -> None:
        preflight(prof, host, settings, session, console.print, should_stop)

    result = Host(prof, host=host, duration_s=duration, record=record, debug=debug or state["debug"],
                  console=console, port=port, started_at=STARTED, monitor=monitor_for(console),
                  before_nodes=before_nodes).run()
    print_summary(result)
    raise typer.Exit(result.exit_code)


def print_summary(result: RunResult) -> None:
    """What happened and where the recording went."""
    colour = "green" if result.exit_code == 0 else "red"
    sim = f", {result.sim_time_s:.1f} s simulated" if result.sim_time_s is not None else ""
    if result.ready_after_s is not None:
        sim += f"; nodes ready after {result.ready_after_s:.2f} s"
    console.print(f"[{colour}]run ended[/{colour}]: {escape(result.reason)} ({result.wall_time_s:.1f} s wall{sim}).")
    if result.topic_counts:
        table = Table(show_header=True, header_style="bold", box=None)
        table.add_column("topic")
        table.add_column("messages", justify="right")
        for topic, n in sorted(result.topic_counts.items()):
            table.add_row(topic, str(n))
        console.print(table)
    if result.dropped:
        total = sum(int(d["count"]) for d in result.dropped)
        console.print(f"[yellow]dropped {total} message(s) that failed to decode[/yellow] (the nodes went on; "
                      f"recorded on topic 'dropped'):")
        for line in result.dropped_lines():
            console.print(f"  {escape(line)}", highlight=False)
    if result.record_path is not None and result.record_path.exists():
        outcome = run_outcome(result.record_path)
        if outcome:
            console.print(f"outcome: {outcome}")
        console.print(f"recording: {result.record_path} ({result.record_path.stat().st_size / 1e6:.1f} MB); "
                      f"node logs: {result.log_dir}; full report: swarmbus report {result.record_path}")


def run_outcome(path: Path) -> str:
    """One line of what the run achieved: targets tracked, distance error, collisions (when recorded)."""
    from swarmbus.analysis.metrics import compute_metrics
    from swarmbus.record.mcap_file import read_recording

    m = compute_metrics(read_recording(path, topics={"truth", "path", "swarm", "targets"})).metrics
    parts = []
    if (n := m.get("targets")) and n.value:
        times = sorted(v.value for k, v in m.items() if k.startswith("target_") and k.endswith("_tracked_s")
                       and v.value is not None)
        at = f" at {', '.join(f'{t:.1f}' for t in times)} s" if times else ""
        parts.append(f"{m['targets_tracked'].value:.0f} of {n.value:.0f} targets tracked{at}")
    if (e := m.get("error_mean_um")) and e.value is not None:
        parts.append(f"distance error mean {e.value:.1f} um, max {m['error_max_um'].value:.1f} um")
    if (c := m.get("collisions")) and c.value is not None:
        parts.append(f"{c.value:.0f} wall collisions")
    return "; ".join(parts)


def verify(prof: Profile, host: str | None = None, record: Path | None = None,
           port: int | None = None) -> CheckResult:
    """What ``check`` and ``up`` refuse before anything runs, with the warnings printed: the world, each plugin's
    check of its parameters, the record path, the topic graph and every host's Zenoh settings."""
    result = check_profile(prof, host, record)
    for name in ([host] if host is not None else list(prof.hosts) or [None]):
        settings = host_hub_settings(prof, name, port)
        where = f"{prof.path}: [zenoh]" + (f" with [hosts.{name}.zenoh]" if name else "")
        make_config(settings, where=where)
        try:
            local_endpoint(settings)
        except SwarmbusError as exc:
            raise SwarmbusError(f"{where}: {exc}") from None
    for warning in result.warnings:
        console.print(f"[yellow]warning:[/yellow] {escape(warning)}", highlight=False, soft_wrap=True)
    return result


def check(profile: Path = typer.Argument(..., help="The profile TOML to validate."),
          as_json: bool = typer.Option(False, "--json", help="Print the result as JSON.")) -> None:
    """Validate a profile (files, keys, plugins, parameters, world, record path, topics) without running it.

    Exit code 0 when it passes (warnings are printed), 2 with a one-paragraph error naming the file and key."""
    prof = load_profile(profile)
    result = verify(prof)
    world = result.world
    if as_json:
        from swarmbus.cli import print_json

        print_json({"ok": True, "profile": str(profile), "rig": prof.rig, "clock": prof.clock["mode"],
                    "nodes": [{"name": n.name, "plugin": n.plugin, "host": n.host} for n in prof.nodes.values()],
                    "world": None if world is None else {"name": world.name,
                                                         "size_um": [world.width_um, world.height_um]},
                    "warnings": list(result.warnings)})
        return
    nodes = ", ".join(f"{n.name} ({n.plugin})" for n in prof.nodes.values())
    where = f"; world {world.name} {world.width_um:g} x {world.height_um:g} um" if world is not None else ""
    Console().print(f"[green]ok[/green]: {escape(str(profile))} — rig {prof.rig}, clock {prof.clock['mode']}, "
                    f"nodes {escape(nodes)}{escape(where)}.", highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command()(up)
    app.command()(check)
