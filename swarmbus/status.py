"""The live status table of a running host: each node's state, message rate and age of its last message."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from rich.table import Table

if TYPE_CHECKING:
    from swarmbus.host import Host

STATE_STYLE = {"running": "green", "starting": "yellow", "restarting": "yellow", "crashed": "red", "stopped": "dim"}


def live_table(host: Host) -> Table:
    """A rich table of the host's nodes as they are now."""
    now = time.monotonic()
    table = Table(title=f"swarmbus up {host.profile.path.name} — rig {host.profile.rig}", expand=False)
    for col in ("node", "plugin", "state", "msg/s", "last msg", "restarts"):
        table.add_column(col, justify="right" if col in ("msg/s", "last msg", "restarts") else "left")
    for name, np_ in host.nodes.items():
        age = f"{now - np_.last_msg:.1f} s" if np_.last_msg is not None else "-"
        style = STATE_STYLE.get(np_.state, "")
        table.add_row(name, np_.spec.plugin, f"[{style}]{np_.state}[/{style}]", f"{np_.rate_hz(now):.1f}", age,
                      str(np_.restarts))
    return table
