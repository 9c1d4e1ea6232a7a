"""The `axes_probe` controller: steps the field through a few directions so that the camera sees where each one
moves the swarm (`swarmbus calibrate axes`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from swarmbus.contract.messages import Command, Swarm
from swarmbus.contract.plugin import Plugin, param


@dataclass
class ProbeParams:
    directions_deg: list[float] = param([0.0, 180.0, 90.0, 270.0, 45.0, 225.0, 135.0, 315.0],
                                        "Field directions in turn (deg, in the image's frame); opposite ones follow "
                                        "each other so the swarm stays where it started")
    step_s: float = param(3.0, "How long each direction is held (s)", ge=0.1)
    settle_s: float = param(1.0, "Field off before each direction, so the swarm comes to rest (s)", ge=0.0)
    gamma_v_rad: float = param(0.5, "Pitch of the field while it drives (rad); within the swarm's gamma_m",
                               ge=0.0, le=math.pi / 2)


def probe_step(t_s: float, n_directions: int, step_s: float, settle_s: float) -> tuple[int, bool]:
    """(index of the direction at time ``t_s`` since the start, whether the field drives then); the index is
    ``n_directions`` once every direction is done."""
    period = step_s + settle_s
    k = int(t_s // period)
    if k >= n_directions:
        return n_directions, False
    return k, t_s - k * period >= settle_s


class AxesProbe(Plugin):
    """Drives the field in each of ``directions_deg`` for ``step_s`` after ``settle_s`` with the field off, then
    switches it off and ends the run. The field is off while the swarm is reported lost. Each command's
    ``segment`` is the direction's index, so the recording says which motion answers which direction."""

    name = "axes_probe"
    kind = "controller"
    Params = ProbeParams
    inputs = ("swarm",)
    outputs = ("command",)
    default_rate_hz = 10.0
    reactive = False

    def start(self) -> None:
        self._t0_ns: int | None = None
        self._swarm: Swarm | None = None
        self._done = False

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "swarm":
            self._swarm = msg

    def on_tick(self, now_ns: int) -> None:
        p = self.params
        if self._t0_ns is None:
            self._t0_ns = now_ns
        k, drive = probe_step((now_ns - self._t0_ns) * 1e-9, len(p.directions_deg), p.step_s, p.settle_s)
        lost = self._swarm is None or self._swarm.lost
        alpha = math.radians(p.directions_deg[min(k, len(p.directions_deg) - 1)])
        self.node.publish("command", Command(stamp_ns=now_ns, alpha_d_rad=alpha, gamma_v_rad=p.gamma_v_rad,
                                             segment=k, enabled=drive and not lost),
                          parents=[self._swarm] if self._swarm is not None else [])
        if k >= len(p.directions_deg) and not self._done:
            self._done = True
            self.node.request_stop("axes probe done")
