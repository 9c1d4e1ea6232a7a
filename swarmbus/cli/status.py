"""``swarmbus status [PROFILE]``: from any machine of a rig, the nodes alive, their hosts, rates and lags.

It joins the bus as a Zenoh client of a hub (this machine's by default), reads the liveliness tokens and
the hosts' ping answers, listens to the data topics for a moment, and names the nodes the profile expects
that are missing. Exit code 1 when a node is missing or nothing answers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from swarmbus.cli.client import open_tool_session
from swarmbus.cli.options import finite
from swarmbus.config.profile import Profile, load_profile
from swarmbus.runtime.host import dropped_lines
from swarmbus.runtime.presence import AliveEntry, PingResult, Traffic, alive, ping, sample_traffic


@dataclass
class NodeRow:
    """One line of the status table."""

    rig: str
    host: str
    node: str
    plugin: str
    state: str
    rate_hz: float | None = None
    topics: str = ""
    age_s: float | None = None
    lag_ms: float | None = None


def status_rows(entries: list[AliveEntry], pings: dict[tuple[str, str], PingResult],
                traffic: dict[tuple[str, str], Traffic], window_s: float, profile: Profile | None,
                now_ns: int) -> list[NodeRow]:
    """Alive nodes first (with what their hosts and traffic say of them), then the expected nodes that are missing."""
    rows: list[NodeRow] = []
    seen: set[tuple[str, str]] = set()
    for e in entries:
        if e.node is None:
            continue
        info = pings.get((e.rig, e.host))
        node_info: dict[str, Any] = (info.info.get("nodes", {}).get(e.node, {}) if info else {})
        t = traffic.get((e.rig, e.node))
        row = NodeRow(e.rig, e.host, e.node, node_info.get("plugin", "?"), node_info.get("state", "alive"))
        if t is not None:
            row.rate_hz = t.rate_hz(window_s)
            row.topics = ", ".join(sorted(t.topics))
            row.age_s = (now_ns - t.last_receipt_ns) * 1e-9
            row.lag_ms = t.last_lag_s * 1e3 if t.last_lag_s is not None else None
        rows.append(row)
        seen.add((e.rig, e.node))
    if profile is not None:
        for spec in profile.nodes.values():
            if (profile.rig, spec.name) not in seen:
                # A host that answers may know the node as starting, restarting or crashed; else it is missing.
                info = pings.get((profile.rig, spec.host))
                state = (info.info.get("nodes", {}).get(spec.name, {}).get("state") if info else None) or "MISSING"
                rows.append(NodeRow(profile.rig, spec.host, spec.name, spec.plugin,
                                    state if state in WAITING else "MISSING" if state == "MISSING" else state))
    return rows


#: States of a node that is not alive yet but not a problem either.
WAITING = ("starting", "restarting")


def status(profile: Path = typer.Argument(None, help="The rig's profile: names the nodes that should be alive."),
           host: str = typer.Option(None, "--host", help="This machine's host in the profile (its hub and certificates)."),
           connect: str = typer.Option(None, "--connect", help="Hub endpoint to ask (default: this machine's hub)."),
           rig: str = typer.Option(None, "--rig", help="Only this rig (default: the profile's rig, else every rig)."),
           window: float = typer.Option(2.0, "--window", help="Seconds to listen for message rates.",
                                        callback=finite("--window (seconds)", gt=0.0, le=3600.0)),
           as_json: bool = typer.Option(False, "--json", help="Print nodes, hosts and what is missing as JSON.")) -> None:
    """List the nodes alive on the bus, their hosts, message rates and lags; name the expected ones missing."""
    prof = load_profile(profile) if profile is not None else None
    rig_key = rig or (prof.rig if prof is not None else "*")
    session, endpoint = open_tool_session(prof, host, connect, "status",
                                          "start `swarmbus up PROFILE --host NAME` (or `swarmbus router`) on this "
                                          "machine, or ask another hub with --connect tcp/ADDRESS:PORT.")
    with session:
        entries = alive(session, rig_key)
        pings = {(r.info.get("rig", rig_key), r.host): r for r in ping(session, rig_key, "*").values()}
        traffic = sample_traffic(session, rig_key, window)
    rows = status_rows(entries, pings, traffic, window, prof, time.time_ns())
    if as_json:
        print_status_json(endpoint, rows, entries, pings, prof)
    console = Console()
    hosts = sorted({(e.rig, e.host) for e in entries if e.node is None})
    table = Table(title=f"swarmbus status via {endpoint} — hosts: "
                  + (", ".join(f"{h} ({r})" for r, h in hosts) or "none"), title_justify="left", expand=False)
    for col in ("rig", "host", "node", "plugin", "state", "msg/s", "topics", "last msg", "lag"):
        table.add_column(col, justify="right" if col in ("msg/s", "last msg", "lag") else "left")
    for r in rows:
        state = f"[bold red]{r.state}[/bold red]" if r.state == "MISSING" else \
            f"[green]{r.state}[/green]" if r.state in ("running", "alive") else f"[yellow]{r.state}[/yellow]"
        table.add_row(r.rig, r.host, r.node, r.plugin, state, "-" if r.rate_hz is None else f"{r.rate_hz:.1f}",
                      escape(r.topics), "-" if r.age_s is None else f"{r.age_s:.2f} s ago",
                      "-" if r.lag_ms is None else f"{r.lag_ms:.1f} ms")
    console.print(table)
    for (r_, h), p in sorted(pings.items()):
        console.print(f"host {h} ({r_}): {p.info.get('hostname', '?')}, clock offset {p.offset_s * 1e3:+.2f} ms, "
                      f"round trip {p.rtt_s * 1e3:.2f} ms, swarmbus {p.info.get('swarmbus', '?')}")
    for (r_, h), p in sorted(pings.items()):
        drops = p.info.get("dropped") or []
        if drops:
            console.print(f"[yellow]host {h} ({r_}): {sum(int(d['count']) for d in drops)} message(s) dropped "
                          f"that failed to decode[/yellow]")
            for line in dropped_lines(drops):
                console.print(f"  {escape(line)}", highlight=False)
    missing = [r for r in rows if r.state not in (*WAITING, "running", "alive")]
    if prof is not None:
        for name in sorted(set(prof.hosts) - {h for _, h in hosts}):
            if prof.nodes_on(name):
                console.print(f"[bold red]host {name} is not on the bus[/bold red]: start `swarmbus up {profile} "
                              f"--host {name}` there, or run `swarmbus doctor {profile} --host {name}` on it.")
    if missing:
        console.print(f"[bold red]{len(missing)} expected node(s) missing or down[/bold red]: "
                      + ", ".join(f"{r.node} (host {r.host}, {r.state})" for r in missing))
        raise typer.Exit(1)
    if not rows:
        console.print(f"[yellow]no node is alive on the bus reached through {endpoint}[/yellow]")
        raise typer.Exit(1)


def print_status_json(endpoint: str, rows: list[NodeRow], entries: list[AliveEntry],
                      pings: dict[tuple[str, str], PingResult], prof: Profile | None) -> None:
    """What ``swarmbus status --json`` prints; exits 1 when an expected node or host is missing or none is alive."""
    from dataclasses import asdict

    from swarmbus.cli import print_json

    on_bus = {e.host for e in entries if e.node is None}
    absent = sorted(h for h in (set(prof.hosts) - on_bus if prof is not None else ()) if prof.nodes_on(h))
    missing = [r.node for r in rows if r.state not in (*WAITING, "running", "alive")]
    print_json({"endpoint": endpoint, "nodes": [asdict(r) for r in rows], "missing": missing,
                "hosts_absent": absent,
                "hosts": [{"rig": r_, "host": h, "hostname": p.info.get("hostname"), "clock_offset_ms": p.offset_s * 1e3,
                           "round_trip_ms": p.rtt_s * 1e3, "swarmbus": p.info.get("swarmbus")}
                          for (r_, h), p in sorted(pings.items())]})
    raise typer.Exit(1 if missing or not rows else 0)


def register(app: typer.Typer) -> None:
    app.command()(status)
