"""The one parents-chain walker (swarmbus.analysis.lineage) over a real MCAP file written and read back."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarmbus.analysis.lineage import Lineage, receipt_clock, wall_clock
from swarmbus.record.mcap_file import McapRecorder, read_recording

#: The fields each topic's type requires besides the header, so the reader keeps the messages.
REQUIRED = {"frame": {"timestamp": {"sec": 0, "nsec": 0}}, "command": {"alpha_d_rad": 0.0, "gamma_v_rad": 0.0}}


def _msg(topic: str, source: str, seq: int, wall_ms: float, parents: tuple[str, ...] = (), **extra: object) -> bytes:
    return json.dumps({"stamp_ns": 0, "source": source, "seq": seq, "parents": list(parents),
                       "wall_ns": int(wall_ms * 1e6), **REQUIRED.get(topic, {}), **extra}).encode()


@pytest.fixture
def lineage(tmp_path: Path) -> Lineage:
    """Two frames; a swarm from each; a plan (0.2 s of planning) from the newer one; commands below them."""
    rec = McapRecorder(tmp_path / "r.mcap")
    rec.write("frame", _msg("frame", "cam", 1, 1000.0), int(1000.5e6))
    rec.write("frame", _msg("frame", "cam", 2, 1100.0), int(1100.5e6))
    rec.write("swarm", _msg("swarm", "det", 1, 1001.0, ("cam/1",)), int(1001.5e6))
    rec.write("swarm", _msg("swarm", "det", 2, 1101.0, ("cam/2",)), int(1101.5e6))
    rec.write("candidates", _msg("candidates", "plan", 1, 1301.0, ("det/2",), paths=[{"target_id": 0, "points_um": [], "length_um": 0.0, "plan_time_s": 0.2}]), int(1301.5e6))
    # Command 1 acts on the old swarm and on the plan: the plan's frame is newer, but not net of planning.
    rec.write("command", _msg("command", "ctl", 1, 1302.0, ("det/1", "plan/1")), int(1302.5e6))
    # Command 2 reaches frame 2 directly and through the plan's branch too: the direct chain is fresher.
    rec.write("command", _msg("command", "ctl", 2, 1303.0, ("plan/1", "det/2")), int(1303.5e6))
    # A message whose parents loop (malformed) and one without wall time (sim clock) end no chain.
    rec.write("swarm", _msg("swarm", "bad", 1, 1400.0, ("bad/2",)), int(1400.5e6))
    rec.write("swarm", _msg("swarm", "bad", 2, 1401.0, ("bad/1",)), int(1401.5e6))
    rec.write("command", _msg("command", "ctl", 3, 0.0, ("det/2",)), int(1500.5e6))
    rec.finish()
    return Lineage(read_recording(tmp_path / "r.mcap"))


def test_freshest_frame_with_and_without_planning(lineage: Lineage) -> None:
    gross = lineage.freshest("frame", wall_clock)
    net = lineage.freshest("frame", wall_clock, net_of_planning=True)
    assert gross("ctl/1").ids == ("cam/2", "det/2", "plan/1", "ctl/1")
    assert gross("ctl/1").planning_s == pytest.approx(0.2) and gross("ctl/1").origin_ns == 1100_000_000
    # Net of 0.2 s of planning, frame 2 (1100 ms) counts as 900 ms: frame 1's chain is fresher.
    assert net("ctl/1").ids == ("cam/1", "det/1", "ctl/1") and net("ctl/1").planning_s == 0.0


def test_a_tie_goes_to_the_shorter_chain(lineage: Lineage) -> None:
    assert lineage.freshest("frame", wall_clock)("ctl/2").ids == ("cam/2", "det/2", "ctl/2")


def test_loops_sim_clock_and_unknown_ids_end_no_chain(lineage: Lineage) -> None:
    walk = lineage.freshest("frame", wall_clock)
    assert walk("bad/1") is None and walk("ctl/3") is None and walk("nobody/1") is None
    # On the recorder's clock the sim-clock command has a time, so it has a chain.
    assert lineage.freshest("frame", receipt_clock)("ctl/3").ids == ("cam/2", "det/2", "ctl/3")


def test_max_depth_bounds_the_walk(lineage: Lineage) -> None:
    assert lineage.freshest("frame", wall_clock, max_depth=1)("ctl/1") is None
    assert lineage.freshest("frame", wall_clock, max_depth=2)("ctl/1").ids == ("cam/1", "det/1", "ctl/1")
    assert [m.id for m in lineage.of_topic("frame")] == ["cam/1", "cam/2"]
