"""The `teleop` controller node: turns a person's `manual` input into commands, and takes and hands back
control of the actuators on the `mode` topic."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from swarmbus.contract.messages import Command, ControlMode, Manual
from swarmbus.contract.plugin import Plugin, param


@dataclass
class TeleopParams:
    deadman_s: float = param(0.5, "Field off when the person's input has been silent this long (s): a closed "
                             "terminal or a lost link never leaves the field on", ge=0.05)
    max_gamma_v_rad: float = param(1.0, "Largest pitch a person may ask for (rad), the swarm's gamma_m", ge=0.0,
                                   le=math.pi / 2)


def manual_command(m: Manual | None, silent_s: float, deadman_s: float, max_gamma: float) -> tuple[bool, bool, float]:
    """(in control, field on, pitch) for the latest input, heard ``silent_s`` ago: a silent input keeps control
    but not the field; the pitch is clipped to ``max_gamma``."""
    if m is None or not m.active:
        return False, False, 0.0
    fresh = silent_s <= deadman_s
    return True, fresh and m.drive, min(max(m.gamma_v_rad, 0.0), max_gamma)


class Teleop(Plugin):
    """A person's controller: while their ``manual`` input says active, it claims control on ``mode`` (the
    actuators then obey only this node) and publishes their direction and pitch as commands at its rate, the
    field off when the input goes silent for ``deadman_s``; when they hand back, it publishes an empty ``mode``
    and the automatic controller's commands count again. Switching needs no restart."""

    name = "teleop"
    kind = "controller"
    Params = TeleopParams
    inputs = ("manual",)
    optional_inputs = ("manual",)  # sent by `swarmbus teleop`, a tool on the bus, not a node of the profile
    outputs = ("command", "mode")
    override_outputs = ("command",)
    default_rate_hz = 10.0
    reactive = False

    def start(self) -> None:
        self._manual: Manual | None = None
        self._in_control = False
        self._heard_ns = 0

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "manual":
            self._manual = msg
            self._heard_ns = self.node.now_ns()  # the run's clock: the input's own stamp is the person's wall clock

    def on_tick(self, now_ns: int) -> None:
        m = self._manual
        wants, drive, gamma = manual_command(m, (now_ns - self._heard_ns) * 1e-9, self.params.deadman_s,
                                             self.params.max_gamma_v_rad)
        parents = [m] if m is not None else []
        if wants != self._in_control:
            self._in_control = wants
            who = m.by if m is not None else ""
            self.node.log.warning("%s %s control", who or "the person", "takes" if wants else "hands back")
            self.node.publish("mode", ControlMode(stamp_ns=now_ns, controller=self.node.name if wants else ""),
                              parents=parents)
        if wants:
            assert m is not None
            self.node.publish("command", Command(stamp_ns=now_ns, alpha_d_rad=m.alpha_d_rad, gamma_v_rad=gamma,
                                                 enabled=drive), parents=parents)
