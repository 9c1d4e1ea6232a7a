"""An in-process closed loop: the simulator's physics, the truth detector's noise, latency and a follower.

It reproduces the sim-clock timeline of a profile run (the swarm seen at time t is detected and controlled
at t; the command takes effect at t + the simulator's command_latency_s and is held until the next one)
without a bus, so that tests and the gain tuner can run many simulated runs quickly. It uses the very code
of the nodes it stands for: the simulator's physics (:mod:`swarmbus_plugins.simulator.physics`) and command
timing, the ``truth`` detector's :class:`~swarmbus_plugins.detectors.truth.DetectionNoise` with the same
seed, and the controllers' :class:`PathFollower`; so for one seed a run gives the very errors that
``swarmbus up`` records for a profile with the same conditions (a ``fixed_path``, a ``truth`` detector).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from swarmbus_plugins.controllers.follower import Law, PathFollower, Shaping
from swarmbus_plugins.detectors.truth import DetectionNoise
from swarmbus_plugins.simulator.node import command_effect_ns
from swarmbus_plugins.simulator.physics import FIELD_OFF, Drive, Setup, Simulation, SwarmModel

from swarmbus.config.world import World
from swarmbus.contract.geometry import distinct_points, point_polyline_distance


@dataclass(frozen=True)
class Rig:
    """What lies between the controller and the swarm: clock step, detection rate, noise and latency."""

    step_s: float = 0.1
    #: Detection rate (Hz): the simulator node's rate, at which it publishes the truth the detector sees.
    fps: float = 10.0
    #: The truth detector's noise_um: std of the detected centre, per axis (um).
    detect_noise_um: float = 0.0
    #: The truth detector's heading_noise_rad (the follower does not use the heading; drawn all the same).
    detect_heading_noise_rad: float = 0.0
    #: The simulator's command_latency_s: a command stamped t takes effect at t + this (s).
    latency_s: float = 0.0
    model: SwarmModel = field(default_factory=SwarmModel)
    substep_s: float = 0.01


@dataclass
class LoopResult:
    """A run's trajectory (true positions at every clock step) and its distance errors to the path."""

    t_s: np.ndarray
    xy_um: np.ndarray
    error_um: np.ndarray
    finished: bool
    finish_s: float
    commands: list = field(default_factory=list)

    @property
    def mean_error_um(self) -> float:
        return float(self.error_um.mean()) if len(self.error_um) else math.inf

    @property
    def max_error_um(self) -> float:
        return float(self.error_um.max()) if len(self.error_um) else math.inf


@functools.lru_cache(maxsize=8)
def _open_world(width_um: float, height_um: float) -> World:
    """A wall-free arena (cached: its clearance raster is computed once)."""
    return World("loop", (width_um, height_um))


def run(law: Law, shaping: Shaping, path_um: object, *, seed: int, duration_s: float, rig: Rig = Rig(),
        world: World | None = None, derivative_tau_s: float = 0.0, start_um: tuple[float, float] | None = None,
        start_heading_rad: float | None = None, keep_commands: bool = False) -> LoopResult:
    """Follow ``path_um`` from its first point (tangent heading unless given) for up to ``duration_s``.

    The run ends early once the follower has finished the path. The error at each clock step is the true
    swarm centre's distance to the path polyline.
    """
    pts = distinct_points(path_um)
    if world is None:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        world = _open_world(float(hi[0] + lo[0]), float(hi[1] + lo[1]))  # symmetric margin around the path
    x0, y0 = start_um if start_um is not None else (float(pts[0, 0]), float(pts[0, 1]))
    heading = start_heading_rad if start_heading_rad is not None else math.atan2(pts[1, 1] - pts[0, 1],
                                                                                 pts[1, 0] - pts[0, 0])
    sim = Simulation(world, rig.model, Setup(start_um=(x0, y0), start_heading_rad=heading, n_targets=0,
                                             substep_s=rig.substep_s), seed=seed)
    noise = DetectionNoise(rig.detect_noise_um, rig.detect_heading_noise_rad, seed)
    follower = PathFollower(law, shaping, derivative_tau_s)
    step_ns = int(round(rig.step_s * 1e9))
    frame_ns = int(round(1e9 / rig.fps))
    n_steps = int(round(duration_s / rig.step_s))
    xs, ys, ts, cmds = [], [], [], []
    next_frame_ns = 0
    finished, finish_s = False, math.nan
    for i in range(n_steps + 1):
        now = i * step_ns
        sw = sim.swarm
        xs.append(sw.x_um)
        ys.append(sw.y_um)
        ts.append(now * 1e-9)
        if now >= next_frame_ns:
            next_frame_ns += frame_ns
            x, y, _ = noise.swarm(sw.x_um, sw.y_um, sw.heading_rad)
            follower.set_path(pts, x, y)
            out = follower.step(x, y, now)
            if keep_commands:
                cmds.append(out)
            drive = Drive(out.alpha_d_rad, out.gamma_v_rad, True) if out.enabled else FIELD_OFF
            sim.schedule(command_effect_ns(now, rig.latency_s), drive)
            if not out.enabled:
                finished, finish_s = True, now * 1e-9
                break
        sim.advance(now + step_ns)
    xy = np.stack([xs, ys], axis=1)
    err = point_polyline_distance(xy, pts)
    return LoopResult(np.asarray(ts), xy, err, finished, finish_s, cmds)
