"""``swarmbus plugins`` lists every installed plugin, its distribution and its parameters."""

from __future__ import annotations

import json

import typer
from rich.console import Console
from rich.table import Table

from swarmbus.config.registry import registry
from swarmbus.contract.errors import SwarmbusError, unknown_name_message
from swarmbus.contract.plugin import KINDS


def plugins(as_json: bool = typer.Option(False, "--json", help="Print JSON instead of tables."),
            kind: str = typer.Option(None, "--kind", help="Only plugins of this kind.")) -> None:
    """List installed plugins: name, kind, distribution, version and parameters."""
    if kind is not None and kind not in KINDS:
        raise SwarmbusError(f"--kind: {unknown_name_message('kind', kind, list(KINDS))}")
    infos = [p for p in sorted(registry().plugins.values(), key=lambda p: (p.kind, p.name))
             if kind is None or p.kind == kind]
    if as_json:
        out = [{"name": p.name, "kind": p.kind, "distribution": p.distribution, "version": p.version,
                "doc": p.doc, "inputs": list(p.cls.inputs), "outputs": list(p.cls.outputs),
                "params": [{"name": q.name, "type": q.type, "default": q.default, "doc": q.doc, "ge": q.ge,
                            "le": q.le, "choices": list(q.choices) if q.choices else None} for q in p.params()]}
               for p in infos]
        typer.echo(json.dumps(out, indent=2, default=str))
        return
    console = Console()
    for p in infos:
        table = Table(title=f"[bold]{p.name}[/bold] ({p.kind}) — {p.distribution} {p.version}", title_justify="left",
                      caption=p.doc, caption_justify="left", expand=False)
        for col in ("parameter", "type", "default", "doc"):
            table.add_column(col, overflow="fold")
        for q in p.params():
            bounds = []
            if q.ge is not None:
                bounds.append(f">= {q.ge}")
            if q.le is not None:
                bounds.append(f"<= {q.le}")
            if q.choices:
                bounds.append("one of " + ", ".join(map(str, q.choices)))
            doc = q.doc + (f" ({'; '.join(bounds)})" if bounds else "")
            table.add_row(q.name, q.type, repr(q.default), doc)
        console.print(table)


def register(app: typer.Typer) -> None:
    app.command()(plugins)
