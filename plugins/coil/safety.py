"""When the coil may carry current: the command watchdog, the enable flag and the lost-swarm timeout.

A pure state machine over explicit times (nanoseconds of the run's clock), so it behaves the same under the
wall and the sim clock and is tested without a bus. The field is permitted only while a command arrived
within ``watchdog_s``, that command asks for the field (``enabled``), the swarm has not been reported lost
for longer than ``lost_timeout_s``, no emergency stop is latched and the driver has not been stopped.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Safety:
    """Tracks the inputs that gate the field; :meth:`check` says whether it may be on, and if not why."""

    watchdog_s: float = 0.5
    lost_timeout_s: float = 1.0
    last_command_ns: int | None = None
    command_enabled: bool = False
    lost_since_ns: int | None = None
    stopped: bool = False
    #: Why the emergency stop is latched (empty while it is not); only a person clears it.
    estop: str = ""

    def on_command(self, now_ns: int, enabled: bool) -> None:
        """A command arrived at ``now_ns``."""
        self.last_command_ns = now_ns
        self.command_enabled = enabled

    def on_swarm(self, now_ns: int, lost: bool) -> None:
        """A detection arrived at ``now_ns``; the lost time counts from the first of a run of lost reports."""
        if not lost:
            self.lost_since_ns = None
        elif self.lost_since_ns is None:
            self.lost_since_ns = now_ns

    def stop(self) -> None:
        """The driver is closing: the field stays off for good."""
        self.stopped = True

    def check(self, now_ns: int) -> tuple[bool, str]:
        """(permitted, reason): reason is empty when the field may be on, else why it must be off."""
        if self.stopped:
            return False, "stopped"
        if self.estop:
            return False, f"e-stop latched: {self.estop}"
        if self.last_command_ns is None:
            return False, "no command yet"
        silent_ns = now_ns - self.last_command_ns
        if silent_ns > round(self.watchdog_s * 1e9):
            silent_s = silent_ns * 1e-9
            return False, f"watchdog: no command for {silent_s:.3f} s (limit {self.watchdog_s:g} s)"
        if not self.command_enabled:
            return False, "command disabled the field"
        if self.lost_since_ns is not None:
            lost_ns = now_ns - self.lost_since_ns
            if lost_ns > round(self.lost_timeout_s * 1e9):
                lost_s = lost_ns * 1e-9
                return False, f"swarm lost for {lost_s:.3f} s (limit {self.lost_timeout_s:g} s)"
        return True, ""
