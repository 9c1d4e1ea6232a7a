"""What `swarmbus up` shows while a host runs: a progress bar of simulated time, or a live table of the nodes
(state, message rate, age of the last message) under the wall clock. Only on a terminal."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

if TYPE_CHECKING:
    from swarmbus.runtime.host import Host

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


class TerminalMonitor:
    """Implements the host's Monitor on a terminal: a progress bar under the sim clock, the table under wall."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self._view: Any = None
        self._task: Any = None

    def start(self, host: Host) -> None:
        if host.clock is not None:
            self._view = Progress(TextColumn("[bold]sim[/bold] {task.fields[t]:>8.1f} s"), BarColumn(),
                                  TimeElapsedColumn(), console=self.console, transient=True)
            self._task = self._view.add_task("sim", total=host.duration_s or None, t=0.0)
        else:
            self._view = Live(live_table(host), console=self.console, refresh_per_second=4, transient=True)
        self._view.start()

    def update(self, host: Host, sim_time_s: float | None) -> None:
        if isinstance(self._view, Progress):
            self._view.update(self._task, completed=sim_time_s, t=sim_time_s)
        elif self._view is not None:
            self._view.update(live_table(host))

    def stop(self) -> None:
        if self._view is not None:
            self._view.stop()
            self._view = None


def monitor_for(console: Console) -> TerminalMonitor | None:
    """A monitor when the console is a terminal; None (plain output) in pipes, logs and CI."""
    return TerminalMonitor(console) if console.is_terminal else None
