"""``swarmbus certs``: a lab certificate authority and host certificates for mutual TLS between hosts."""

from __future__ import annotations

from pathlib import Path

import typer


def certs(out: Path = typer.Argument(..., help="Folder for ca.pem, ca.key and the hosts' NAME.pem / NAME.key."),
          host: list[str] = typer.Option([], "--host", metavar="NAME=ADDR,...",
                                         help="A host and the addresses or DNS names its peers dial (repeatable)."),
          days: int = typer.Option(825, "--days", min=1, help="Validity of the host certificates in days."),
          ca_days: int = typer.Option(3650, "--ca-days", min=1, help="Validity of a new CA in days."),
          new_ca: bool = typer.Option(False, "--new-ca", help="Replace an existing CA (every host then needs new "
                                                              "certificates).")) -> None:
    """Make (or reuse) the lab CA in OUT and a certificate for every --host; keep ca.key off the rig."""
    from swarmbus.rig.certs import load_ca, make_ca, make_host_cert, parse_host

    hosts = [parse_host(h) for h in host]
    if (out / "ca.pem").exists() and not new_ca:
        ca = load_ca(out)
        typer.echo(f"using the CA in {out / 'ca.pem'}")
    else:
        ca = make_ca(out, days=ca_days)
        typer.echo(f"made a new CA: {out / 'ca.pem'} (keep {out / 'ca.key'} off the rig)")
    for name, addrs in hosts:
        path = make_host_cert(out, ca, name, addrs, days=days)
        typer.echo(f"host {name}: {path} and {out / (name + '.key')} for {', '.join([name, *addrs])}")


def register(app: typer.Typer) -> None:
    app.command()(certs)
