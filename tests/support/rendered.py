"""A rendered rig's identification run in one process, for the fit's benchmark (not in the wheel).

profiles/rig/identify.toml (or a layer over it) run as `swarmbus up` runs it, without the bus: the simulator's
physics and camera (its frames mounted, dropped and encoded as the node does), the profile's blob detector and its
excite controller, each the plugin's own code, closed at the camera rate; a command answering a detection
acts at its stamp plus the simulator's command latency, as the node schedules it; with the profile's seed the
run is the one `swarmbus up` records (tests/test_fit_seen.py). About 6 s for 300 s.
The truth comes apart: the plant's model, its latency, and the whole mobility factor at every frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.excitation.node import Excite
from swarmbus_plugins.simulator.fitter import base_simulator
from swarmbus_plugins.simulator.identify import Commands, Detections
from swarmbus_plugins.simulator.node import (
    FRAME_DROPS,
    Simulator,
    command_drive,
    command_effect_ns,
    mount_image,
    render_options,
    simulation_setup,
    swarm_model,
)
from swarmbus_plugins.simulator.physics import Simulation
from swarmbus_plugins.simulator.render import Camera, decode_frame, encode_frame

from support.plants import Plant, Record
from swarmbus.config.profile import load_profile
from swarmbus.contract.messages import Swarm
from swarmbus.contract.streams import stream_rng
from swarmbus.contract.testing import make_plugin


@dataclass(frozen=True)
class SeenPlant(Plant):
    """A rendered rig's plant: the fit's model plus what a seen ribbon adds (the slip, the end exchange). Its
    detection jitter is the frames' own, no plant value (NaN). A rig with a mobility map or ceiling has a speed
    scale that varies over the arena and the day; its v_max is the one the recording saw (v_max times ``day``,
    the whole mobility factor's mean over the fitted part)."""

    day: float = 1.0

    def truth(self) -> dict[str, float]:
        m = self.model
        return {**super().truth(), "v_max_um_s": m.v_max_um_s * self.day, "slip_max_um_s": m.slip_max_um_s,
                "end_exchange_um": m.end_exchange_um}


def _node(nodes: dict[str, Any], plugin: str) -> dict[str, Any]:
    return next(spec.get("params", {}) for spec in nodes.values() if spec.get("plugin") == plugin)


def identify_rendered(profile: Path, seed: int | None = None,
                      duration_s: float | None = None) -> tuple[SeenPlant, Record, Simulator]:
    """The identification run of ``profile`` (a simulator, a blob detector and the excite controller) for its
    clock's duration or ``duration_s``, every node seeded with ``seed`` (None: the profile's, as `swarmbus up`
    seeds them, so the run is the rig's own message for message): the plant, the recording and the simulator's
    parameters."""
    prof = load_profile(profile)
    seed = prof.seed if seed is None else seed
    nodes = prof.data["nodes"]
    p = base_simulator(nodes)[1]
    world = prof.world()
    model = swarm_model(p)
    sim = Simulation(world, model, simulation_setup(p), seed=seed)
    camera = Camera(world, render_options(p), seed=seed + 1)
    detector, _ = make_plugin(BlobDetector, _node(nodes, "blob"), world=world)
    excite, excite_node = make_plugin(Excite, _node(nodes, "excite"), world=world, seed=seed)
    drops = stream_rng(seed, FRAME_DROPS)
    step_ns = int(round(1e9 / p.camera_fps))
    end_ns = int(round((prof.data["clock"]["duration_s"] if duration_s is None else duration_s) * 1e9))
    cmd, det, truth, mobility = [], [], [], []
    now = 0
    while now <= end_ns and excite_node.stop_reason is None:
        sim.advance(now)
        s = sim.swarm
        pose = Swarm(stamp_ns=now, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad, length_um=sim.length_um)
        image = mount_image(camera.render(pose, [], sim.shape), p.camera_mount_rad, p.camera_mount_mirrored)
        if not (p.camera_drop_share and drops.random() < p.camera_drop_share):  # a dropped frame: no detection
            found, _ = detector.detect(decode_frame(encode_frame(image, p.frame_format, p.jpeg_quality)), now)
            excite.on_message("swarm", found)
            c = excite_node.published.pop()[1]
            det.append((now / 1e9, found.x_um, found.y_um, found.heading_rad, found.lost))
            cmd.append((now / 1e9, c.alpha_d_rad, c.gamma_v_rad, c.enabled))
            truth.append((s.x_um, s.y_um))
            mobility.append(sim.mobility_factor())
            sim.schedule(command_effect_ns(now, p.command_latency_s), command_drive(c))
        now += step_ns
    c_a, d_a = np.array(cmd), np.array(det)
    record = Record(Commands(c_a[:, 0], c_a[:, 1], c_a[:, 2], c_a[:, 3] > 0),
                    Detections(d_a[:, 0], d_a[:, 1], d_a[:, 2], d_a[:, 3], d_a[:, 4] > 0),
                    np.array(truth), np.array(mobility))
    return SeenPlant(model, p.command_latency_s, float("nan")), record, p
