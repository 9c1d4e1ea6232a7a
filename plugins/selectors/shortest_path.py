"""The shortest-path selection strategy (Section II-B, eq. 6): the immediate target is the one whose path
is shortest; every other target is pending."""

from __future__ import annotations

from typing import Any

from swarmbus.contract.messages import Candidates, PlannedPath, SelectedPath
from swarmbus.contract.plugin import Plugin


def select_shortest(paths: list[PlannedPath]) -> tuple[PlannedPath | None, list[int]]:
    """The successful path of least length tau_i (eq. 6; ties go to the lower target id) and the ids of the
    other targets, which are pending."""
    ok = [p for p in paths if p.success and len(p.points_um) >= 1]
    best = min(ok, key=lambda p: (p.length_um, p.target_id), default=None)
    pending = sorted({p.target_id for p in paths} - ({best.target_id} if best else set()))
    return best, pending


class ShortestPath(Plugin):
    """Selects the shortest successful candidate path (eq. 6) and publishes it as ``path``.

    On each ``candidates`` message it publishes one ``SelectedPath``: the chosen path's points and length with its
    target as the immediate target and the other candidates' targets as ``pending_ids``. With no successful
    candidate it publishes ``target_id = -1`` and no points, so a controller knows to stop. No parameters.
    """

    name = "shortest_path"
    kind = "selector"
    inputs = ("candidates",)
    outputs = ("path",)

    def on_message(self, topic: str, msg: Any) -> None:
        if topic != "candidates" or not isinstance(msg, Candidates):
            return
        best, pending = select_shortest(msg.paths)
        if best is None:
            out = SelectedPath(stamp_ns=msg.stamp_ns, target_id=-1, points_um=[], length_um=0.0, pending_ids=pending)
        else:
            out = SelectedPath(stamp_ns=msg.stamp_ns, target_id=best.target_id, points_um=list(best.points_um),
                       length_um=best.length_um, pending_ids=pending)
        self.node.publish("path", out, parents=[msg])
