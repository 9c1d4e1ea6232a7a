"""``swarmbus router``: a Zenoh router for labs whose network needs one (every host connects to it)."""

from __future__ import annotations

import signal
import threading
from pathlib import Path

import typer
from rich.console import Console

from swarmbus.cli.options import finite
from swarmbus.config.profile import load_profile
from swarmbus.config.zenoh import DEFAULT_HUB_PORT, host_hub_settings, hub_settings
from swarmbus.runtime.bus import check_port_free, open_session


def router(listen: list[str] = typer.Option(None, "--listen", help="Endpoint to listen on (repeatable); default "
                                            f"tcp/127.0.0.1:{DEFAULT_HUB_PORT}."),
           connect: list[str] = typer.Option(None, "--connect", help="Endpoint of another router (repeatable)."),
           profile: Path = typer.Option(None, "--profile", help="Take [zenoh] (TLS, access control) from this profile."),
           host: str = typer.Option(None, "--host", help="With --profile: also merge [hosts.NAME.zenoh]."),
           duration: float = typer.Option(None, "--duration", help="Stop after S seconds (default: until Ctrl-C).",
                                          callback=finite("--duration (seconds)", gt=0.0))) -> None:
    """Run a Zenoh session in router mode until Ctrl-C; no multicast scouting, so hosts connect by endpoint."""
    settings = host_hub_settings(load_profile(profile), host) if profile is not None else hub_settings({})
    if listen:
        settings["listen"] = {**settings.get("listen", {}), "endpoints": list(listen)}
    if connect:
        settings["connect"] = {**settings.get("connect", {}), "endpoints": list(connect)}
    for ep in settings["listen"]["endpoints"]:
        check_port_free(ep, "swarmbus router --listen")
    console = Console(stderr=True)
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with open_session(settings, where="swarmbus router") as session:
            console.print(f"router {session.zid()} listening on {', '.join(settings['listen']['endpoints'])}"
                          + (f", connecting to {', '.join(settings['connect']['endpoints'])}"
                             if settings.get("connect", {}).get("endpoints") else "") + "; Ctrl-C stops it.")
            interrupted = stop.wait(duration)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    console.print("router stopped.")
    if interrupted:  # Ctrl-C or SIGTERM, not the end of --duration
        raise typer.Exit(130)


def register(app: typer.Typer) -> None:
    app.command()(router)
