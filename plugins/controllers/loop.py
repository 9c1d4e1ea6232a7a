"""An in-process closed loop: the simulator's physics, a sampled camera, detection noise, latency, a follower.

It reproduces the sim-clock timeline of a profile run (the swarm seen at time t is controlled at t and the
command acts from t on, held for a clock step) without a bus, so that tests and the gain tuner can run many
simulated runs quickly. The physics are the simulator plugin's own (:mod:`swarmbus_plugins.simulator.physics`).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from swarmbus_plugins.controllers import geometry
from swarmbus_plugins.controllers.follower import Law, PathFollower, Shaping
from swarmbus_plugins.simulator.physics import FIELD_OFF, Drive, Setup, Simulation, SwarmModel

from swarmbus.world import World


@dataclass(frozen=True)
class Rig:
    """What lies between the controller and the swarm: clock step, camera, detection noise and latency."""

    step_s: float = 0.1
    #: Camera frame rate (fps); the controller sees the swarm only at frame times.
    fps: float = 10.0
    #: Standard deviation of the detected centre (um per axis), the detector's error.
    detect_noise_um: float = 0.0
    #: Delay from a frame to the field acting on the swarm (s), on top of the sample-and-hold; whole steps.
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
    pts = geometry.as_points(path_um)
    if world is None:
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        world = _open_world(float(hi[0] + lo[0]), float(hi[1] + lo[1]))  # symmetric margin around the path
    x0, y0 = start_um if start_um is not None else (float(pts[0, 0]), float(pts[0, 1]))
    heading = start_heading_rad if start_heading_rad is not None else math.atan2(pts[1, 1] - pts[0, 1],
                                                                                 pts[1, 0] - pts[0, 0])
    sim = Simulation(world, rig.model, Setup(start_um=(x0, y0), start_heading_rad=heading, n_targets=0,
                                             substep_s=rig.substep_s), seed=seed)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    follower = PathFollower(law, shaping, derivative_tau_s)
    follower.set_path(pts, x0, y0)
    step_ns = int(round(rig.step_s * 1e9))
    frame_ns = int(round(1e9 / rig.fps))
    delay_steps = int(round(rig.latency_s / rig.step_s))
    pending: deque[Drive] = deque([FIELD_OFF] * delay_steps)
    n_steps = int(round(duration_s / rig.step_s))
    xs, ys, ts, cmds = [], [], [], []
    next_frame_ns = 0
    drive = FIELD_OFF
    finished, finish_s = False, math.nan
    for i in range(n_steps + 1):
        now = i * step_ns
        sw = sim.swarm
        xs.append(sw.x_um)
        ys.append(sw.y_um)
        ts.append(now * 1e-9)
        if now >= next_frame_ns:
            next_frame_ns += frame_ns
            nx, ny = (rng.normal(0.0, rig.detect_noise_um, 2) if rig.detect_noise_um > 0 else (0.0, 0.0))
            out = follower.step(sw.x_um + nx, sw.y_um + ny, now)
            if keep_commands:
                cmds.append(out)
            drive = Drive(out.alpha_d_rad, out.gamma_v_rad, out.enabled)
            if not out.enabled:
                finished, finish_s = True, now * 1e-9
                break
        pending.append(drive)
        sim.set_drive(pending.popleft())
        sim.advance(now + step_ns)
    xy = np.stack([xs, ys], axis=1)
    err = np.array([geometry.distance_to_path(pts, x, y) for x, y in xy])
    return LoopResult(np.asarray(ts), xy, err, finished, finish_s, cmds)
