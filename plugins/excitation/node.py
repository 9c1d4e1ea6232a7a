"""The ``excite`` controller node: a thin wrapper over :mod:`.law` that also stops on a lost swarm."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from swarmbus_plugins.excitation.law import Excitation, box_clearance, planned, safe_direction, schedule

from swarmbus.contract.messages import Command, Swarm
from swarmbus.contract.plugin import Plugin, param


@dataclass
class ExciteParams:
    """Parameters of the excitation; angles in rad, times in s, lengths in um."""

    duration_s: float = param(240.0, "length of the excitation; then the field goes off and the run ends (s)",
                              ge=1.0)
    segment_s: float = param(4.0, "length of one step or sweep (s)", ge=0.5)
    gamma_min_rad: float = param(0.15, "smallest pitch commanded (rad)", ge=0.0, le=math.pi / 2)
    gamma_max_rad: float = param(0.9, "largest pitch commanded (rad); keep it at or below the swarm's gamma_m",
                                 ge=0.0, le=math.pi / 2)
    sweep_rate_rad_s: float = param(0.8, "turn rate of the direction sweeps (rad/s)", ge=0.0)
    margin_um: float = param(350.0, "within this clearance of a wall or the border only directions leading away "
                             "are commanded (um)", ge=0.0)
    lost_stop_s: float = param(2.0, "with the swarm lost this long the field goes off and the run ends (s)",
                               ge=0.0)


class Excite(Plugin):
    """A safe excitation for identification: seeded steps and sweeps of alpha_d and gamma_v.

    On every ``swarm`` it commands the excitation's (alpha_d, gamma_v) for the time since its first detection
    (segments of ``segment_s``: steps, direction sweeps at ``sweep_rate_rad_s``, pitch ramps between
    ``gamma_min_rad`` and ``gamma_max_rad``, in a cycle shuffled by the node's seed). Within ``margin_um`` of a
    wall or the arena's border (the profile's world, else none) only directions leading away are commanded.
    While the swarm is lost the field is off; lost for ``lost_stop_s`` or after ``duration_s`` the field goes
    off for good and the node asks the host to end the run. Record it and run `swarmbus fit` on the recording.
    """

    name: ClassVar[str] = "excite"
    kind: ClassVar[str] = "controller"
    Params: ClassVar[type] = ExciteParams
    inputs: ClassVar[tuple[str, ...]] = ("swarm",)
    outputs: ClassVar[tuple[str, ...]] = ("command",)

    def start(self) -> None:
        p: ExciteParams = self.params
        if p.gamma_max_rad < p.gamma_min_rad:
            raise ValueError(f"excite.params: gamma_max_rad ({p.gamma_max_rad}) must be at least gamma_min_rad "
                             f"({p.gamma_min_rad})")
        self.exc = Excitation(p.segment_s, p.gamma_min_rad, p.gamma_max_rad, p.sweep_rate_rad_s, p.margin_um)
        self.plan = schedule(self.exc, self.node.seed, int(math.ceil(p.duration_s / p.segment_s)) + 1)
        world = self.node.world
        if world is not None:
            raster = world.raster(10.0)
            self.clearance = lambda x, y: float(raster.clearance_at(np.array([[x, y]]))[0])
        else:
            self.clearance = box_clearance(math.inf, math.inf)
        self._t0: int | None = None
        self._lost_since: int | None = None
        self._done = False

    def on_message(self, topic: str, msg: Any) -> None:
        if topic != "swarm":
            return
        swarm: Swarm = msg
        if self._t0 is None and not swarm.lost:
            self._t0 = swarm.stamp_ns
        cmd = self.command(swarm)
        self.node.publish("command", cmd, parents=[swarm])

    def command(self, swarm: Swarm) -> Command:
        """The command answering one detection (the field off when lost, finished or not started)."""
        p: ExciteParams = self.params
        off = Command(stamp_ns=swarm.stamp_ns, alpha_d_rad=0.0, gamma_v_rad=0.0, enabled=False)
        if self._done or self._t0 is None:
            return off
        if swarm.lost:
            self._lost_since = self._lost_since if self._lost_since is not None else swarm.stamp_ns
            if (swarm.stamp_ns - self._lost_since) / 1e9 >= p.lost_stop_s:
                self._finish("swarm lost")
            return off
        self._lost_since = None
        t = (swarm.stamp_ns - self._t0) / 1e9
        if t >= p.duration_s:
            self._finish("excitation finished")
            return off
        alpha, gamma = planned(self.exc, self.plan, t)
        alpha = safe_direction(alpha, swarm.x_um, swarm.y_um, self.exc, self.clearance)
        return Command(stamp_ns=swarm.stamp_ns, alpha_d_rad=alpha, gamma_v_rad=gamma, enabled=True)

    def _finish(self, reason: str) -> None:
        self._done = True
        self.node.request_stop(reason)
