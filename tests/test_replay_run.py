"""Replay of a real recording: the recorded detections drive RRT* instead of ORRT*, on the same situations."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmbus.analysis.metrics import eta_pairs
from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError
from swarmbus.record.mcap_file import read_recording
from swarmbus.record.replay_profile import parse_replace, replay_profile
from swarmbus.runtime.bus import free_port
from swarmbus.runtime.host import Host

PROFILES = Path(__file__).resolve().parents[1] / "profiles" / "ab"
pytestmark = pytest.mark.slow  # every test replays a real recorded run


@pytest.fixture(scope="module")
def orrt_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("orrt") / "orrt.mcap"
    res = Host(load_profile(PROFILES / "planner-orrt.toml"), duration_s=2.0, record=out, port=free_port()).run()
    assert res.exit_code == 0, res.reason
    return out


def test_replay_with_a_replaced_planner(orrt_run: Path, tmp_path: Path) -> None:
    reps = [parse_replace(f"planner={PROFILES / 'planner-rrt.toml'}")]
    assert reps[0].table["plugin"] == "rrt_star"
    profile, duration = replay_profile(orrt_run, reps, speed=0)
    assert profile.nodes["replay"].params["topics"] == ["swarm", "targets", "truth"]
    out = tmp_path / "replay.mcap"
    res = Host(profile, duration_s=duration, record=out, port=free_port()).run()
    assert res.exit_code == 0, res.reason
    a, b = read_recording(orrt_run), read_recording(out)
    # The replay carries exactly the recorded detections, and no recorded plan.
    swarm = [(m.stamp_ns, m.data["x_um"], m.data["y_um"]) for m in a.messages if m.topic == "swarm"]
    assert [(m.stamp_ns, m.data["x_um"], m.data["y_um"]) for m in b.messages if m.topic == "swarm"] == swarm
    planners = {p["planner"] for m in b.messages if m.topic == "candidates" for p in m.data["paths"]}
    assert planners == {"rrt_star"}
    # Every plan of the replay answers a situation of the recording: eta over all of them.
    pairs = eta_pairs(a, b)
    n_plans = sum(1 for m in a.messages if m.topic == "candidates" for p in m.data["paths"] if p["success"])
    assert len(pairs) == n_plans >= 3 and all(p.ratio > 0 for p in pairs)


def test_wall_clock_replay_at_speed(orrt_run: Path, tmp_path: Path) -> None:
    profile, duration = replay_profile(orrt_run, [], speed=4.0, topics=["swarm", "targets"])
    assert duration == pytest.approx(2.0 / 4 + 1.0, abs=0.2)
    out = tmp_path / "wall.mcap"
    res = Host(profile, duration_s=duration + 1.0, record=out, port=free_port()).run()
    assert res.exit_code == 0, res.reason
    b = read_recording(out)
    n = sum(1 for m in read_recording(orrt_run).messages if m.topic == "swarm")
    stamps = [m.stamp_ns for m in b.messages if m.topic == "swarm"]
    assert len(stamps) == n
    # Stamps moved to wall time, four times faster than recorded.
    assert (stamps[-1] - stamps[0]) / 1e9 == pytest.approx((n - 1) * 0.1 / 4, abs=0.01)


def test_replace_errors(orrt_run: Path) -> None:
    with pytest.raises(SwarmbusError, match="NODE=PROFILE"):
        parse_replace("planner")
    with pytest.raises(SwarmbusError, match="no node 'nope'"):
        parse_replace(f"planner={PROFILES / 'planner-rrt.toml'}:nope")
    with pytest.raises(SwarmbusError, match="frame"):
        replay_profile(orrt_run, [parse_replace("detector=blob")], speed=0)
