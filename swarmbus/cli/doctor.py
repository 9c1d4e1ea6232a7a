"""``swarmbus doctor rig.toml --host NAME``: the pre-flight check of one machine of a rig, loud and specific."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from swarmbus.cli.options import finite
from swarmbus.config.profile import load_profile
from swarmbus.rig.doctor import DEFAULT_WAIT_S, Check, run_doctor

MARK = {"ok": "[green]ok[/green]", "warn": "[yellow]warn[/yellow]", "fail": "[bold red]FAIL[/bold red]"}


def doctor(profile: Path = typer.Argument(..., help="The rig's profile TOML."),
           host: str = typer.Option(None, "--host", help="The host this machine is ([hosts.NAME])."),
           wait: float = typer.Option(DEFAULT_WAIT_S, "--wait", help="Seconds to wait for the other hosts to answer.",
                                      callback=finite("--wait (seconds)", gt=0.0, le=3600.0)),
           as_json: bool = typer.Option(False, "--json", help="Print the checks as JSON.")) -> None:
    """Check endpoints, certificates, the other hosts (clock offset, round trip) and plugin versions."""
    prof = load_profile(profile)
    checks = run_doctor(prof, host, wait_s=wait)
    if as_json:
        from swarmbus.cli import print_json

        print_json({"profile": str(profile), "host": host, "rig": prof.rig, "passed": not any(c.failed for c in checks),
                    "checks": [{"name": c.name, "status": c.status, "detail": c.detail, "fix": c.fix} for c in checks]})
        if any(c.failed for c in checks):
            raise typer.Exit(1)
        return
    console = Console()
    print_checks(console, checks, f"swarmbus doctor {profile.name} --host {host or 'local'} (rig {prof.rig})")
    failed = [c for c in checks if c.failed]
    if failed:
        console.print(f"[bold red]{len(failed)} check(s) failed[/bold red]: a host with preflight = true refuses to "
                      f"start its nodes, the actuator included, until they pass.")
        raise typer.Exit(1)
    warned = sum(c.status == "warn" for c in checks)
    console.print(f"[green]all {len(checks)} checks passed[/green]" + (f" ({warned} warning(s))" if warned else "") + ".")


def print_checks(console: Console, checks: list[Check], title: str) -> None:
    """The checks as a table: status, what was checked, what was found and how to fix it."""
    table = Table(title=title, title_justify="left", expand=False, show_lines=False)
    for col in ("", "check", "found", "fix"):
        table.add_column(col, overflow="fold")
    for c in checks:
        table.add_row(MARK[c.status], escape(c.name), escape(c.detail), escape(c.fix) if c.status != "ok" else "")
    console.print(table)


def register(app: typer.Typer) -> None:
    app.command()(doctor)
