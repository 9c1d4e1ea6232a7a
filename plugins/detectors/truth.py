"""The `truth` detector node: the simulator's ground truth passed through as detections, optionally noisy."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np

from swarmbus.contract.messages import Swarm, Target, Targets, Truth
from swarmbus.contract.plugin import Plugin, param

#: Mixed into the node's seed so the detection noise is a stream of its own (not the simulator's).
NOISE_STREAM = 0x7A17


class DetectionNoise:
    """Gaussian detection error: per axis ``noise_um`` on every centre, ``heading_noise_rad`` on the heading.

    One stream of draws seeded from ``seed``: three standard normals per swarm (x, y, heading) and two per
    target (x, y), drawn whether or not the standard deviations are zero, so the same seed gives the same
    errors. With both deviations zero the values pass through unchanged.
    """

    def __init__(self, noise_um: float, heading_noise_rad: float, seed: int) -> None:
        self.noise_um = noise_um
        self.heading_noise_rad = heading_noise_rad
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed) % 2**63, NOISE_STREAM]))

    def swarm(self, x_um: float, y_um: float, heading_rad: float) -> tuple[float, float, float]:
        """The detected centre and heading of a swarm at this true pose."""
        nx, ny, nh = self.rng.standard_normal(3).tolist()
        h = heading_rad + self.heading_noise_rad * nh
        if self.heading_noise_rad:
            h = (h + math.pi) % (2 * math.pi) - math.pi
        return x_um + self.noise_um * nx, y_um + self.noise_um * ny, h

    def target(self, x_um: float, y_um: float) -> tuple[float, float]:
        """The detected centre of a target at this true centre."""
        nx, ny = self.rng.standard_normal(2).tolist()
        return x_um + self.noise_um * nx, y_um + self.noise_um * ny


@dataclass
class TruthParams:
    noise_um: float = param(0.0, "std of the Gaussian error of every detected centre, per axis (um)", ge=0.0)
    heading_noise_rad: float = param(0.0, "std of the Gaussian error of the detected swarm heading (rad)", ge=0.0)


class TruthDetector(Plugin):
    """Publishes the simulator's truth as if it were detected, so a study isolates planning and control.

    Model: each ``truth`` message becomes a ``swarm`` (``Truth.swarm``) and a ``targets`` message
    (``Truth.targets``), both stamped with the truth's ``stamp_ns`` and parented on it. By default the
    detector is perfect. With ``noise_um`` > 0 every detected centre (swarm and targets) gets an independent
    Gaussian error of that standard deviation per axis, and with ``heading_noise_rad`` > 0 the swarm heading
    one of that deviation (wrapped to [-pi, pi)); the draws come from the node's seed, so a run repeats
    exactly. This models a camera detector's error without rendering frames: for the paper's rig (a ribbon
    swarm of about 200 um imaged at 10 fps) a few um of centroid jitter, from the ribbon's changing outline
    under the rotating field and from segmentation, is the order to expect (profiles/ab/circle-base.toml
    uses 3 um and 0.05 rad). A lost swarm is passed on as lost, without noise.
    """

    name = "truth"
    kind = "detector"
    Params = TruthParams
    inputs = ("truth",)
    outputs = ("swarm", "targets")

    def start(self) -> None:
        p: TruthParams = self.params
        self.noise = DetectionNoise(p.noise_um, p.heading_noise_rad, self.node.seed)

    def on_message(self, topic: str, msg: Any) -> None:
        if topic != "truth":
            return
        truth: Truth = msg
        s = truth.swarm
        x, y, h = (s.x_um, s.y_um, s.heading_rad) if s.lost else self.noise.swarm(s.x_um, s.y_um, s.heading_rad)
        swarm = Swarm(stamp_ns=truth.stamp_ns, x_um=x, y_um=y, heading_rad=h,
                      length_um=s.length_um, confidence=s.confidence, lost=s.lost)
        targets = Targets(stamp_ns=truth.stamp_ns, targets=[self._target(t) for t in truth.targets])
        self.node.publish("swarm", swarm, parents=[truth])
        self.node.publish("targets", targets, parents=[truth])

    def _target(self, t: Target) -> Target:
        x, y = self.noise.target(t.x_um, t.y_um)
        return msgspec.structs.replace(t, x_um=x, y_um=y)
