"""``swarmbus report`` on a real recording: the table, the figures, the CSV; and a recording without topics."""

from __future__ import annotations

from pathlib import Path

import pytest
from support.cli import swarmbus

from swarmbus.config.profile import load_profile
from swarmbus.contract.messages import Swarm, encode
from swarmbus.record.mcap_file import McapRecorder
from swarmbus.runtime.bus import free_port
from swarmbus.runtime.host import Host

PROFILES = Path(__file__).resolve().parents[1] / "profiles" / "ab"


@pytest.fixture(scope="module")
def planner_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("planner") / "orrt.mcap"
    res = Host(load_profile(PROFILES / "planner-orrt.toml"), duration_s=3.0, record=out, port=free_port()).run()
    assert res.exit_code == 0, res.reason
    return out


@pytest.mark.slow
def test_report_prints_table_and_writes_figures(planner_run: Path, tmp_path: Path) -> None:
    proc = swarmbus("report", str(planner_run), "--out", str(tmp_path), timeout=60)
    assert proc.returncode == 0, proc.stderr
    for label in ("distance error, mean", "planned path length, mean", "planner achieved rate", "wall collisions"):
        assert label in proc.stdout
    for suffix in ("trajectory.png", "error.png", "speed.png", "metrics.csv", "plans.csv"):
        f = tmp_path / f"orrt-{suffix}"
        assert f.exists() and f.stat().st_size > 100, suffix
    assert f.read_text().splitlines()[0].startswith("t_s,planner,target_id,length_um")
    assert (tmp_path / "orrt-trajectory.png").read_bytes()[:4] == b"\x89PNG"


def test_report_names_missing_topics(tmp_path: Path) -> None:
    path = tmp_path / "bare.mcap"
    rec = McapRecorder(path)
    for i in range(20):
        rec.write("swarm", encode(Swarm(stamp_ns=i * 100_000_000, x_um=5.0 * i, y_um=1.0)), i)
    rec.finish()
    proc = swarmbus("report", str(path), "--no-figures", timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "executed trajectory length" in proc.stdout
    assert "needs topic 'path'" in proc.stdout and "needs topic 'candidates'" in proc.stdout


def test_report_of_missing_file_is_one_paragraph(tmp_path: Path) -> None:
    proc = swarmbus("report", str(tmp_path / "nope.mcap"), timeout=60)
    assert proc.returncode == 2 and "recording not found" in proc.stderr and "Traceback" not in proc.stderr
