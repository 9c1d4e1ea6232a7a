"""The paper's error in both readings in ``swarmbus report``: cross-track and reference-point error, from truth and
from detections, the controller's recorded M_d or the report's own; and a real run of the reference-point
reading (docs/twin.md section 7)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from support.cli import swarmbus

from swarmbus.analysis.metrics import ReferenceOptions, compute_metrics, metrics_of
from swarmbus.config.profile import load_profile
from swarmbus.contract.messages import Command, SelectedPath, Swarm, Truth, encode
from swarmbus.record.mcap_file import McapRecorder, read_recording
from swarmbus.runtime.bus import free_port
from swarmbus.runtime.host import Host

PROFILES = Path(__file__).resolve().parents[1] / "profiles" / "ab"
STEP_NS = 100_000_000


def _write(path: Path, n: int = 100, speed_um_s: float = 10.0, with_reference: bool = False,
           with_truth: bool = True) -> Path:
    """A straight 2000 um path; the detected swarm on it at ``speed_um_s``, the truth 3 um beside it; the
    commands carry an M_d 5 um ahead of the detection when ``with_reference``."""
    rec = McapRecorder(path)
    rec.write("path", encode(SelectedPath(stamp_ns=0, target_id=1, points_um=[(0.0, 0.0), (2000.0, 0.0)],
                                          length_um=2000.0, source="selector", seq=1)), 0)
    for i in range(n):
        stamp = i * STEP_NS
        x = speed_um_s * i * STEP_NS / 1e9
        sw = Swarm(stamp_ns=stamp, x_um=x, y_um=0.0, source="detector", seq=i + 1)
        if with_truth:
            rec.write("truth", encode(Truth(stamp_ns=stamp, swarm=Swarm(stamp_ns=stamp, x_um=x, y_um=3.0),
                                            source="sim", seq=i + 1)), stamp)
        rec.write("swarm", encode(sw), stamp + 1)
        extra = {"e_along_um": 5.0, "e_cross_um": 0.0, "ref_x_um": x + 5.0, "ref_y_um": 0.0} if with_reference else {}
        cmd = Command(stamp_ns=stamp, alpha_d_rad=0.0, gamma_v_rad=0.5, e_um=5.0 if with_reference else 0.0,
                      source="controller", seq=i + 1, **extra)
        rec.write("command", encode(cmd), stamp + 2)
    rec.finish()
    return path


def test_both_sources_of_the_cross_track_error_are_reported(tmp_path: Path) -> None:
    m = compute_metrics(read_recording(_write(tmp_path / "r.mcap"))).flat()
    assert m["error_mean_um"] == pytest.approx(3.0)  # truth, as before: the existing key keeps its meaning
    assert m["error_detected_mean_um"] == pytest.approx(0.0)
    assert m["error_detected_max_um"] == pytest.approx(0.0)


def test_the_recorded_reference_point_is_used_when_the_controller_recorded_it(tmp_path: Path) -> None:
    m = compute_metrics(read_recording(_write(tmp_path / "r.mcap", with_reference=True)))
    v = m.flat()
    assert v["ref_recorded"] == 1
    assert v["ref_error_detected_mean_um"] == pytest.approx(5.0)
    assert v["ref_error_mean_um"] == pytest.approx(math.hypot(5.0, 3.0))  # truth against the same M_d
    assert v["ref_lag_mean_um"] == pytest.approx(5.0)
    assert "recorded M_d" in m.metrics["ref_error_mean_um"].label
    assert {"ref_error_um", "ref_error_detected_um", "error_detected_um"} <= set(m.series)


def test_without_a_recorded_m_d_the_report_places_one_at_the_runs_pace(tmp_path: Path) -> None:
    m = compute_metrics(read_recording(_write(tmp_path / "r.mcap", speed_um_s=10.0)))
    v = m.flat()
    assert v["ref_recorded"] == 0
    assert v["ref_speed_um_s"] == pytest.approx(10.0)
    assert v["ref_error_detected_max_um"] < 0.5  # a swarm keeping its own pace has no lag
    assert "the run's pace" in m.metrics["ref_error_mean_um"].label


def test_a_stated_reference_speed_gives_the_lag_up_to_the_wait_bound(tmp_path: Path) -> None:
    rec = read_recording(_write(tmp_path / "r.mcap", n=200, speed_um_s=10.0, with_reference=True))
    v = compute_metrics(rec, reference=ReferenceOptions(speed_um_s=20.0, max_lag_um=50.0)).flat()
    assert v["ref_recorded"] == 0  # a stated speed overrides the recorded M_d
    assert v["ref_speed_um_s"] == 20.0
    # the report's M_d gains 10 um/s on the swarm, then waits 50 um ahead
    assert v["ref_lag_max_um"] == pytest.approx(50.0)
    assert v["ref_error_detected_max_um"] == pytest.approx(50.0)
    unbounded = compute_metrics(rec, reference=ReferenceOptions(speed_um_s=20.0, max_lag_um=0.0)).flat()
    assert unbounded["ref_lag_max_um"] == pytest.approx(10.0 * 19.9, rel=0.01)


def test_a_detections_only_recording_reports_the_reference_from_detections(tmp_path: Path) -> None:
    m = compute_metrics(read_recording(_write(tmp_path / "r.mcap", with_reference=True, with_truth=False)))
    v = m.flat()
    assert v["ref_error_mean_um"] == pytest.approx(5.0) and "swarm" in m.metrics["ref_error_mean_um"].label
    assert "ref_error_detected_mean_um" not in v  # the same samples: no second row


def test_report_json_carries_the_new_rows_and_refuses_a_negative_speed(tmp_path: Path) -> None:
    path = _write(tmp_path / "r.mcap", with_reference=True)
    proc = swarmbus("report", str(path), "--no-figures", "--json", timeout=60)
    assert proc.returncode == 0, proc.stderr
    keys = json.loads(proc.stdout)["metrics"]
    for key in ("error_mean_um", "error_detected_mean_um", "ref_error_mean_um", "ref_error_detected_p95_um",
                "ref_lag_mean_um", "ref_recorded"):
        assert key in keys
    bad = swarmbus("report", str(path), "--reference-speed", "-3", timeout=60)
    assert bad.returncode == 2 and "--reference-speed" in bad.stderr and "Traceback" not in bad.stderr


def test_a_profile_in_the_reference_point_reading_runs_and_tracks(tmp_path: Path) -> None:
    """A real run (nodes in their processes, the paper rig's circle): the commands say which reading made them,
    M_d leads the swarm along the circle at the profile's speed and the swarm keeps close to it."""
    out = tmp_path / "ref.mcap"
    res = Host(load_profile(PROFILES / "paper-circle-sm-reference.toml"), duration_s=12.0, record=out,
               port=free_port()).run()
    assert res.exit_code == 0, res.reason
    rec, m = metrics_of(str(out))
    cmds = [msg.data for msg in rec.messages if msg.topic == "command" and msg.data.get("enabled")]
    assert len(cmds) > 80 and all("e_along_um" in c and "ref_x_um" in c for c in cmds)
    md = np.array([(c["ref_x_um"], c["ref_y_um"]) for c in cmds])
    assert np.allclose(np.hypot(md[:, 0] - 1500.0, md[:, 1] - 1500.0), 500.0, atol=5.0)  # M_d on the circle
    travelled = float(np.hypot(*np.diff(md, axis=0).T).sum())
    assert 0.8 * 30.0 * 11.0 < travelled < 30.0 * 12.0 + 5.0  # at the reference speed (30 um/s), no faster
    v = m.flat()
    assert v["ref_recorded"] == 1
    assert v["ref_error_mean_um"] < 40.0  # tracks: the swarm stays within a fraction of its 196 um length
    assert v["error_mean_um"] < 30.0
