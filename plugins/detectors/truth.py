"""The `truth` detector node: the simulator's ground truth passed through as detections, optionally noisy."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgspec

from swarmbus.contract.messages import Swarm, Target, Targets, Truth
from swarmbus.contract.plugin import Plugin, param
from swarmbus.contract.streams import stream_rng

#: Mixed into the node's seed so the detection noise is a stream of its own (not the simulator's).
NOISE_STREAM = 0x7A17
#: Mixed into the node's seed for the dropped frames and glitches: a stream apart from the noise's, so that
#: turning them on leaves every other detection's error as it was.
FAULT_STREAM = 0xFA17


class DetectionNoise:
    """Gaussian detection error: per axis ``noise_um`` on every centre, ``heading_noise_rad`` on the heading.

    One stream of draws seeded from ``seed``: three standard normals per swarm (x, y, heading) and two per
    target (x, y), drawn whether or not the standard deviations are zero, so the same seed gives the same
    errors. With both deviations zero the values pass through unchanged.
    """

    def __init__(self, noise_um: float, heading_noise_rad: float, seed: int) -> None:
        self.noise_um = noise_um
        self.heading_noise_rad = heading_noise_rad
        self.rng = stream_rng(seed, NOISE_STREAM)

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


class DetectorFaults:
    """A real detector's faults: frames it drops (``dropped_share`` of them, at random: busy) and glitches
    (``glitch_share`` of the swarm detections put off the swarm by 0.5-1.5 times ``glitch_um`` in a random
    direction: it took something else for the swarm), drawn from a stream of their own and only where a share is
    above 0, so a detector without faults draws nothing."""

    def __init__(self, dropped_share: float, glitch_share: float, glitch_um: float, seed: int) -> None:
        self.dropped_share, self.glitch_share, self.glitch_um = dropped_share, glitch_share, glitch_um
        self.rng = stream_rng(seed, FAULT_STREAM)

    def dropped(self) -> bool:
        """Whether this frame is dropped."""
        return self.dropped_share > 0 and bool(self.rng.random() < self.dropped_share)

    def glitch(self) -> tuple[float, float]:
        """This swarm detection's glitch offset (um; 0, 0 for a good detection)."""
        if self.glitch_share <= 0:
            return 0.0, 0.0
        u, angle, size = self.rng.random(3).tolist()
        if u >= self.glitch_share:
            return 0.0, 0.0
        r = self.glitch_um * (0.5 + size)
        return r * math.cos(2 * math.pi * angle), r * math.sin(2 * math.pi * angle)


@dataclass
class TruthParams:
    noise_um: float = param(0.0, "std of the Gaussian error of every detected centre, per axis (um)", ge=0.0)
    heading_noise_rad: float = param(0.0, "std of the Gaussian error of the detected swarm heading (rad)", ge=0.0)
    dropped_share: float = param(0.0, "share of the frames dropped at random: no swarm or targets message for "
                                 "them (a busy detector)", ge=0.0, le=0.95)
    glitch_share: float = param(0.0, "share of the swarm detections that are glitches, put 0.5-1.5 times "
                                "glitch_um off the swarm (the detector taking something else for it)",
                                ge=0.0, le=0.5)
    glitch_um: float = param(150.0, "a glitch's typical distance from the swarm (um)", ge=0.0)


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
    uses 3 um and 0.05 rad). A lost swarm is passed on as lost, without noise. A real detector's faults, as
    `swarmbus fit` measures them on a rig's recording, can be given too: ``dropped_share`` of the frames get no
    message at all, and ``glitch_share`` of the swarm detections are put about ``glitch_um`` off the swarm
    (``DetectorFaults``; their own stream, so the noise stays as it was).
    """

    name = "truth"
    kind = "detector"
    Params = TruthParams
    inputs = ("truth",)
    outputs = ("swarm", "targets")

    def start(self) -> None:
        p: TruthParams = self.params
        self.noise = DetectionNoise(p.noise_um, p.heading_noise_rad, self.node.seed)
        self.faults = DetectorFaults(p.dropped_share, p.glitch_share, p.glitch_um, self.node.seed)

    def on_message(self, topic: str, msg: Any) -> None:
        if topic != "truth":
            return
        truth: Truth = msg
        s = truth.swarm
        x, y, h = (s.x_um, s.y_um, s.heading_rad) if s.lost else self.noise.swarm(s.x_um, s.y_um, s.heading_rad)
        targets = Targets(stamp_ns=truth.stamp_ns, targets=[self._target(t) for t in truth.targets])
        if self.faults.dropped():  # after the noise's draws, which a dropped frame does not shift
            return
        if not s.lost:
            dx, dy = self.faults.glitch()
            x, y = x + dx, y + dy
        swarm = Swarm(stamp_ns=truth.stamp_ns, x_um=x, y_um=y, heading_rad=h,
                      length_um=s.length_um, confidence=s.confidence, lost=s.lost)
        self.node.publish("swarm", swarm, parents=[truth])
        self.node.publish("targets", targets, parents=[truth])

    def _target(self, t: Target) -> Target:
        x, y = self.noise.target(t.x_um, t.y_um)
        return msgspec.structs.replace(t, x_um=x, y_um=y)
