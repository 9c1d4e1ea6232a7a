"""Metrics from real recordings: a short circle run, a recording missing topics, a truncated file."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from swarmbus.analysis.metrics import (
    compute_metrics,
    eta_pairs,
    metrics_of,
    windowed_speed,
)
from swarmbus.config.profile import load_profile
from swarmbus.contract.messages import Candidates, PlannedPath, Swarm, encode
from swarmbus.record.mcap_file import McapRecorder, read_recording
from swarmbus.runtime.bus import free_port
from swarmbus.runtime.host import Host

PROFILES = Path(__file__).resolve().parents[1] / "profiles" / "ab"


@pytest.fixture(scope="module")
def circle_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("circle") / "run.mcap"
    res = Host(load_profile(PROFILES / "circle-sm.toml"), duration_s=4.0, record=out, port=free_port()).run()
    assert res.exit_code == 0, res.reason
    return out


@pytest.mark.slow
def test_circle_run_metrics(circle_run: Path) -> None:
    rec, m = metrics_of(str(circle_run))
    v = m.flat()
    assert not rec.truncated
    # The swarm starts on the circle and the tuned SM controller keeps it within a few micrometres.
    assert 0 < v["error_mean_um"] < 20 and v["error_max_um"] >= v["error_p95_um"] >= v["error_p50_um"]
    # About 45 um/s for about 4 s.
    assert 100 < v["trajectory_length_um"] < 250
    assert 25 < v["speed_mean_um_s"] < 60
    assert v["collisions"] == 0
    t, err = m.series["error_um"]
    assert len(t) == len(err) > 30
    assert any("'candidates'" in p for p in m.problems)  # a fixed path has no planner; the rest is reported


def test_missing_topics_are_named_and_the_rest_reported(tmp_path: Path) -> None:
    path = tmp_path / "swarm-only.mcap"
    rec = McapRecorder(path)
    for i in range(50):
        msg = Swarm(stamp_ns=i * 100_000_000, x_um=10.0 * i, y_um=0.0, source="detector", seq=i + 1)
        rec.write("swarm", encode(msg), log_time_ns=i)
    rec.finish()
    m = compute_metrics(read_recording(path))
    assert m.flat()["trajectory_length_um"] == pytest.approx(490.0)
    assert m.flat()["speed_mean_um_s"] == pytest.approx(100.0)
    text = " | ".join(m.problems)
    for topic in ("'path'", "'candidates'", "'truth'", "'command'"):
        assert topic in text
    assert "error_mean_um" not in m.metrics


@pytest.mark.slow
def test_truncated_recording_is_read_as_far_as_it_goes(circle_run: Path, tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    shutil.copy(circle_run, cut)
    data = cut.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    full = read_recording(circle_run)
    rec, m = metrics_of(str(cut))
    assert rec.truncated
    assert 0 < len(rec.messages) < len([x for x in full.messages])
    assert "error_mean_um" in m.metrics and m.flat()["duration_s"] < 4.0
    assert any("truncated" in p for p in m.problems)


@pytest.mark.parametrize(("base", "other"), [("orrt_star", "rrt_star"), ("mine", "theirs")])
def test_eta_within_one_recording(tmp_path: Path, base: str, other: str) -> None:
    """Planners are told apart by the recorded ``planner`` field, whatever their names; the caller names A."""
    path = tmp_path / "two-planners.mcap"
    rec = McapRecorder(path)
    for i, (lo, lr) in enumerate([(1000.0, 1500.0), (900.0, 1800.0)]):
        paths = [PlannedPath(target_id=0, points_um=[(0, 0), (lo, 0)], length_um=lo, plan_time_s=0.1, planner=base),
                 PlannedPath(target_id=0, points_um=[(0, 0), (lr, 0)], length_um=lr, plan_time_s=0.5, planner=other)]
        rec.write("candidates", encode(Candidates(stamp_ns=i * 500_000_000, paths=paths, source="p", seq=i + 1)), i)
    rec.finish()
    r = read_recording(path)
    assert [p.ratio for p in eta_pairs(r, planner_a=base, planner_b=other)] == [1.5, 2.0]
    assert [p.ratio for p in eta_pairs(r, planner_a=other, planner_b=base)] == [1 / 1.5, 0.5]
    m = compute_metrics(r, eta_baseline=base)
    assert m.flat()["eta_median"] == pytest.approx(1.75)
    assert m.flat()["planner_rate_hz"] == pytest.approx(2.0)
    assert compute_metrics(r, eta_baseline=other).flat()["eta_median"] == pytest.approx((1 / 1.5 + 0.5) / 2)
    assert "eta_median" not in compute_metrics(r).flat()  # no baseline named: no ratio of unknown direction
    with pytest.raises(ValueError, match="planner_a and planner_b"):
        eta_pairs(r)


def test_windowed_speed_of_uniform_motion() -> None:
    t = np.arange(0, 10, 0.1)
    xy = np.c_[3.0 * t, 4.0 * t]
    ts, v = windowed_speed(t, xy, 1.0)
    assert len(v) > 80 and np.allclose(v, 5.0)
