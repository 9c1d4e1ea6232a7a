"""The shortest-path selection strategy (eq. 6)."""

from __future__ import annotations

from swarmbus_plugins.selectors import ShortestPath

from swarmbus.contract.messages import Candidates, PlannedPath, SelectedPath
from swarmbus.contract.testing import make_plugin


def planned(tid: int, length: float, success: bool = True) -> PlannedPath:
    return PlannedPath(target_id=tid, points_um=[(0.0, 0.0), (length, 0.0)], length_um=length, plan_time_s=0.01,
                       success=success)


def test_picks_the_shortest_successful_path_and_marks_the_rest_pending() -> None:
    plugin, node = make_plugin(ShortestPath)
    msg = Candidates(stamp_ns=5, paths=[planned(1, 900.0), planned(2, 400.0, success=False), planned(3, 700.0)])
    plugin.on_message("candidates", msg)
    out = node.last("path")
    assert isinstance(out, SelectedPath)
    assert (out.target_id, out.length_um, out.pending_ids, out.stamp_ns) == (3, 700.0, [1, 2], 5)
    assert out.points_um == [(0.0, 0.0), (700.0, 0.0)]


def test_no_candidate_selects_nothing() -> None:
    plugin, node = make_plugin(ShortestPath)
    plugin.on_message("candidates", Candidates(stamp_ns=1, paths=[]))
    assert (node.last("path").target_id, node.last("path").points_um) == (-1, [])
    plugin.on_message("candidates", Candidates(stamp_ns=2, paths=[planned(4, 10.0, success=False)]))
    out = node.last("path")
    assert (out.target_id, out.points_um, out.pending_ids) == (-1, [], [4])
