"""What the predictive selectors (`intercept`, `tour`) share: the node that forecasts the targets, measures the
swarm's speed, publishes aim points for the planner and the selected path with its intercepts.

Only the decision differs (:meth:`PredictiveSelector.decide`). The planner is reached through the contract
alone: its ``candidates`` (planned to the aim points where the planner reads the ``aim`` topic, see
:class:`swarmbus.contract.messages.Aims`) and nothing else, so any planner plugin works.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from swarmbus_plugins.prediction import Arena, trajectory

from swarmbus.contract.messages import (
    Aim,
    Aims,
    Candidates,
    Intercept,
    PlannedPath,
    SelectedPath,
    Swarm,
    Targets,
)
from swarmbus.contract.plugin import Plugin, param

from .reckoning import Forecast, Meeting, meet
from .shortest_path import select_shortest
from .travel import TravelMap


@dataclass
class PredictiveParams:
    horizon_s: float = param(240.0, "how far ahead targets are predicted and meetings sought (s)", ge=1.0)
    dt_s: float = param(0.5, "time step of the target forecasts (s)", ge=0.05, le=10.0)
    exact_bounces: bool = param(False, "trace bounces as finely as the simulator does (slower near walls); "
                                "false traces them coarsely, a few degrees off at rounded corners")
    speed_um_s: float = param(35.0, "the swarm's speed along a path until it has been measured (um/s)", ge=1.0)
    speed_window_s: float = param(2.0, "the swarm's speed is its displacement over this window (s)", ge=0.2)
    speed_tau_s: float = param(20.0, "time constant of the running mean of the measured speed (s)", ge=0.1)
    min_speed_um_s: float = param(10.0, "the speed reckoned with is at least this (um/s); slower windows (the "
                                  "swarm stopped or blocked) are not counted", ge=0.1)
    reach_fraction: float = param(0.5, "a meeting needs the swarm within this fraction of the target's radius "
                                  "of its centre", ge=0.0, le=1.0)
    hysteresis_s: float = param(3.0, "the immediate target changes only for a gain of more than this (s)", ge=0.0)
    buffer_um: float = param(0.0, "buffer sigma_h of the travel map (um); 0 takes the candidates' sigma_h_um",
                             ge=0.0)
    cell_um: float = param(40.0, "grid pitch of the travel map (um); grows on large worlds", ge=5.0)
    aim: bool = param(True, "publish each target's intercept point on 'aim' for the planner to plan to")
    aim_valid_s: float = param(2.0, "how long an aim point stays valid for the planner (s)", ge=0.1)


#: sigma_h = c_h * l_s / 2 for the default c_h = 1.75 and the paper's swarm length of 200 um (eq. 1).
DEFAULT_BUFFER_UM = 175.0


class SpeedMeter:
    """The swarm's speed along its path: displacement over ``window_s``, a running mean with time constant
    ``tau_s`` over the windows faster than ``floor`` (a stopped or blocked swarm is not its speed)."""

    def __init__(self, prior_um_s: float, window_s: float, tau_s: float, floor_um_s: float) -> None:
        self.value = prior_um_s
        self.window_s, self.tau_s, self.floor = window_s, tau_s, floor_um_s
        self.samples: deque[tuple[float, float, float]] = deque()
        self.measured = False

    def add(self, t_s: float, x_um: float, y_um: float) -> None:
        self.samples.append((t_s, x_um, y_um))
        while self.samples and t_s - self.samples[0][0] > self.window_s:
            t0, x0, y0 = self.samples.popleft()
            span = t_s - t0
            v = math.hypot(x_um - x0, y_um - y0) / span if span > 0 else 0.0
            if v >= self.floor:
                a = 1.0 - math.exp(-span / self.tau_s) if self.measured else 1.0
                self.value += a * (v - self.value)
                self.measured = True


class PredictiveSelector(Plugin):
    """Base of the predictive selectors (see the module's doc)."""

    kind: ClassVar[str] = "selector"
    inputs: ClassVar[tuple[str, ...]] = ("candidates", "swarm", "targets")
    outputs: ClassVar[tuple[str, ...]] = ("path", "aim")

    def start(self) -> None:
        p = self.params
        self._swarm: Swarm | None = None
        self._targets: Targets | None = None
        self.speed = SpeedMeter(p.speed_um_s, p.speed_window_s, p.speed_tau_s, p.min_speed_um_s)
        self.current: int | None = None
        self._arena: Arena | None = None
        self._travel: TravelMap | None = None
        if self.node.world is not None:
            # Built now, not in the first cycle (a second or two on a large world): the buffer of a swarm of
            # the paper's 200 um at c_h = 1.75 unless buffer_um says otherwise; rebuilt if the planner's differs.
            self._arena = Arena(self.node.world)
            self.travel_map(DEFAULT_BUFFER_UM)

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "swarm" and isinstance(msg, Swarm):
            self._swarm = msg
            if not msg.lost:
                self.speed.add(msg.stamp_ns * 1e-9, msg.x_um, msg.y_um)
        elif topic == "targets" and isinstance(msg, Targets):
            self._targets = msg
        elif topic == "candidates" and isinstance(msg, Candidates):
            self.node.publish("path", self.select(msg), parents=[m for m in (msg, self._swarm, self._targets) if m is not None])

    # --- the decision -------------------------------------------------------------------------------------
    def decide(self, travel: TravelMap, start_um: np.ndarray, forecasts: dict[int, Forecast], speed: float,
               reach: float, direct: dict[int, Meeting]) -> tuple[int | None, list[int], float]:
        """The immediate target, the visiting order and the predicted makespan (s from the reference time)."""
        raise NotImplementedError

    # --- the node -----------------------------------------------------------------------------------------
    def travel_map(self, sigma_um: float) -> TravelMap:
        """The travel map of the node's world for the buffer (built on first use, and again if the buffer
        changes by more than 15 %)."""
        buffer = self.params.buffer_um or sigma_um or DEFAULT_BUFFER_UM
        if self._travel is None or abs(self._travel.buffer_um - buffer) > 0.15 * self._travel.buffer_um:
            self._travel = TravelMap(self.node.world, buffer, self.params.cell_um)
        return self._travel

    def forecasts(self, targets: Targets, ref_ns: int) -> dict[int, Forecast]:
        """Every active target's forecast, times counted from ``ref_ns``."""
        p = self.params
        if self._arena is None:
            self._arena = Arena(self.node.world)
        times = np.arange(0.0, p.horizon_s + 1e-9, p.dt_s)
        out = {}
        for t in targets.targets:
            if not t.active:
                continue
            lag = max((ref_ns - targets.stamp_ns) * 1e-9, 0.0)
            fine = dict(min_step_um=0.1, margin_px=1.5) if p.exact_bounces else dict(min_step_um=0.5, margin_px=0.0)
            traj = trajectory(self._arena, t.x_um, t.y_um, t.vx_um_s, t.vy_um_s, t.radius_um, p.horizon_s + lag,
                              **fine)
            out[t.id] = Forecast(t.id, times, traj.at(times + lag), t.radius_um)
        return out

    def select(self, msg: Candidates) -> SelectedPath:
        """The selected path for one ``candidates`` message."""
        t0 = time.perf_counter()
        swarm, targets = self._swarm, self._targets
        active = [t for t in (targets.targets if targets else []) if t.active]
        if swarm is None or swarm.lost or not active or self.node.world is None:
            best, pending = select_shortest(msg.paths)
            return self._path(msg, best, pending, [], [], 0.0, t0)
        ref_ns = swarm.stamp_ns
        travel = self.travel_map(msg.sigma_h_um)
        fcs = self.forecasts(targets, ref_ns)
        speed = max(self.speed.value, self.params.min_speed_um_s)
        reach = self.params.reach_fraction * float(np.mean([f.radius_um for f in fcs.values()]))
        start = np.array([swarm.x_um, swarm.y_um])
        direct = {i: meet(travel, start, 0.0, f, speed, reach) for i, f in fcs.items()}
        chosen, order, span = self.decide(travel, start, fcs, speed, reach, direct)
        by_id = {p.target_id: p for p in msg.paths if p.success and p.points_um}
        if chosen not in by_id:
            # The planner has no path to it yet (a new target, or its aim not planned yet): the next in order.
            chosen = next((i for i in order if i in by_id), None)
        self.current = chosen
        best = by_id.get(chosen) if chosen is not None else None
        if best is None:
            best, _ = select_shortest(msg.paths)
        pending = sorted({p.target_id for p in msg.paths} - ({best.target_id} if best else set()))
        shift = (ref_ns - msg.stamp_ns) * 1e-9
        intercepts = [Intercept(target_id=i, t_s=(m.t_s + shift) if m.reachable else -1.0,
                                x_um=float(m.xy_um[0]), y_um=float(m.xy_um[1]), reachable=m.reachable,
                                reason=m.reason) for i, m in sorted(direct.items())]
        if self.params.aim:
            aims = [Aim(target_id=i, x_um=float(m.xy_um[0]), y_um=float(m.xy_um[1]))
                    for i, m in sorted(direct.items()) if m.reachable]
            self.node.publish("aim", Aims(stamp_ns=msg.stamp_ns, aims=aims, valid_s=self.params.aim_valid_s),
                              parents=[m for m in (msg, swarm, targets) if m is not None])
        return self._path(msg, best, pending, intercepts, order, span + shift if np.isfinite(span) else 0.0, t0)

    def _path(self, msg: Candidates, best: PlannedPath | None, pending: list[int], intercepts: list[Intercept],
              order: list[int], span: float, t0: float) -> SelectedPath:
        elapsed = time.perf_counter() - t0
        if best is None:
            return SelectedPath(stamp_ns=msg.stamp_ns, target_id=-1, points_um=[], length_um=0.0, pending_ids=pending,
                                intercepts=intercepts, order=order, makespan_s=span, select_time_s=elapsed)
        return SelectedPath(stamp_ns=msg.stamp_ns, target_id=best.target_id, points_um=list(best.points_um),
                            length_um=best.length_um, pending_ids=pending, intercepts=intercepts, order=order,
                            makespan_s=span, select_time_s=elapsed)
