"""The `truth` detector node: the simulator's ground truth passed through as detections."""

from __future__ import annotations

from typing import Any

import msgspec

from swarmbus.messages import Swarm, Targets, Truth
from swarmbus.plugin import Plugin


class TruthDetector(Plugin):
    """Publishes the simulator's truth as if it were detected, so a study isolates planning and control.

    Model: a perfect detector. Each ``truth`` message becomes a ``swarm`` (a copy of ``Truth.swarm``) and a
    ``targets`` message (a copy of ``Truth.targets``), both stamped with the truth's ``stamp_ns`` and
    parented on it. No parameters.
    """

    name = "truth"
    kind = "detector"
    inputs = ("truth",)
    outputs = ("swarm", "targets")

    def on_message(self, topic: str, msg: Any) -> None:
        if topic != "truth":
            return
        truth: Truth = msg
        s = truth.swarm
        swarm = Swarm(stamp_ns=truth.stamp_ns, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad,
                      length_um=s.length_um, confidence=s.confidence, lost=s.lost)
        targets = Targets(stamp_ns=truth.stamp_ns,
                          targets=[msgspec.structs.replace(t) for t in truth.targets])
        self.node.publish("swarm", swarm, parents=[truth])
        self.node.publish("targets", targets, parents=[truth])
