"""``swarmbus estop [PROFILE]``: from any machine of a rig, switch every actuator off at once and latch it off.

It joins the bus as a Zenoh client of a hub (this machine's by default, or ``--connect``), sets the latch and
confirms that the rig's hosts hold it. ``--clear`` releases it; only a person does that. Exit code 1 when
no host of the rig confirmed the latch, because then nobody is known to have switched anything off.
"""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from swarmbus.cli.client import open_tool_session
from swarmbus.config.profile import load_profile
from swarmbus.runtime.estop import query_estop, send_estop

CONFIRM_S = 3.0


def estop(profile: Path = typer.Argument(None, help="The rig's profile (its rig name, this host's hub and certificates)."),
          clear: bool = typer.Option(False, "--clear", help="Release the latch: actuators follow commands again."),
          reason: str = typer.Option("", "--reason", help="Why, for the log of every host."),
          host: str = typer.Option(None, "--host", help="This machine's host in the profile (its hub and certificates)."),
          connect: str = typer.Option(None, "--connect", help="Hub endpoint to use (default: this machine's hub)."),
          rig: str = typer.Option(None, "--rig", help="The rig (default: the profile's rig, else 'default').")) -> None:
    """Latch the rig's emergency stop (every actuator off at once and kept off), or release it with --clear."""
    prof = load_profile(profile) if profile is not None else None
    rig_name = rig or (prof.rig if prof is not None else "default")
    console = Console()
    session, endpoint = open_tool_session(prof, host, connect, "estop",
                                          "the latch could not be sent. Use the rig's hardware stop, or ask another "
                                          "hub with --connect tcp/ADDRESS:PORT.")
    with session:
        sent = send_estop(session, rig_name, not clear, reason)
        deadline = time.monotonic() + CONFIRM_S
        while True:
            views = query_estop(session, rig_name)
            holding = sorted(h for h, s in views.items() if s.latched == sent.latched and s.wall_ns == sent.wall_ns)
            if holding or time.monotonic() > deadline:
                break
            time.sleep(0.1)
    what = "E-STOP latched" if sent.latched else "e-stop cleared"
    if not holding:
        console.print(f"[bold red]{what} on rig {escape(rig_name)!r}, but no host confirmed it within {CONFIRM_S:g} s"
                      f"[/bold red] (hub {escape(endpoint)}): nobody is known to hold the latch. Is `swarmbus up` "
                      f"running for this rig? Use the hardware stop if the field may be on.")
        raise typer.Exit(1)
    others = sorted(set(views) - set(holding))
    tail = f"; not yet confirmed by {', '.join(others)}" if others else ""
    if sent.latched:
        console.print(f"[bold red]{what}[/bold red] on rig {escape(rig_name)!r} by {escape(sent.by)}: hosts "
                      f"{', '.join(holding)} hold it{tail}. Every actuator is off and stays off until `swarmbus estop "
                      f"--clear`.")
    else:
        console.print(f"[yellow]{what}[/yellow] on rig {escape(rig_name)!r} by {escape(sent.by)} (hosts "
                      f"{', '.join(holding)}){tail}: actuators follow commands again.")


def register(app: typer.Typer) -> None:
    app.command()(estop)
