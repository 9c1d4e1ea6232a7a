"""Studies over real runs: compare with reuse, a sweep with its plots, a Dask cluster on loopback."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest

from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError
from swarmbus.record.mcap_file import read_recording
from swarmbus.study.runner import (
    compare_variants,
    median_ci,
    paired_test,
    parse_vary,
    run_study,
    sweep_variants,
    write_report,
)

PROFILES = Path(__file__).resolve().parents[1] / "profiles" / "ab"
PAIR = [PROFILES / "circle-sm.toml", PROFILES / "circle-pid.toml"]


def messages(path: str) -> list[tuple[str, str]]:
    """Every recorded message with its topic, minus the receipt times and order: what determinism promises."""
    return sorted((m.topic, json.dumps(m.data, sort_keys=True)) for m in read_recording(path).messages)


def sim_metrics(row: dict) -> dict[str, float]:
    """A run's metrics except the wall-clock latencies (the machine's timing, not the simulated run's)."""
    return {k: v for k, v in row["metrics"].items() if not k.startswith("latency_")}


@pytest.mark.slow
def test_compare_writes_report_and_resumes(tmp_path: Path) -> None:
    variants = compare_variants(PAIR)
    seen: list[int] = []
    res = run_study(variants, [1, 2], tmp_path, jobs=2, duration_s=2.0, progress=lambda d, t, r: seen.append(d))
    assert [r["exit_code"] for r in res.rows] == [0, 0, 0, 0], [r.get("reason") for r in res.rows]
    assert seen[-1] == 4 and res.reused == 0
    summary, md = write_report(res, "swarmbus compare ...")
    text = md.read_text()
    assert "| distance error, mean (truth) |" in text and "circle-pid" in text and "figures/metrics.png" in text
    rows = list(csv.DictReader((tmp_path / "runs.csv").read_text().splitlines()))
    assert [(r["variant"], r["seed"]) for r in rows] == [("circle-sm", "1"), ("circle-sm", "2"),
                                                         ("circle-pid", "1"), ("circle-pid", "2")]
    assert all(float(r["error_mean_um"]) > 0 for r in rows)
    # Seeds change the run; the same seed gives the same run (sim clock): seed 1 run again from scratch
    # records the same messages and gives the same metrics.
    assert rows[0]["error_mean_um"] != rows[1]["error_mean_um"]
    rerun = run_study(variants[:1], [1], tmp_path / "rerun", jobs=1, duration_s=2.0)
    assert rerun.reused == 0 and rerun.rows[0]["exit_code"] == 0
    assert messages(rerun.rows[0]["record"]) == messages(res.rows[0]["record"])
    assert sim_metrics(rerun.rows[0]) == sim_metrics(res.rows[0])
    assert messages(res.rows[0]["record"]) != messages(res.rows[1]["record"])
    assert (tmp_path / "figures" / "trajectory-circle-sm.png").exists()
    # The frames were dropped from the kept recordings (the simulator did render them), the metrics kept.
    assert load_profile(PAIR[0]).nodes["sim"].params["camera_fps"] > 0
    for row in res.rows:
        kept = read_recording(row["record"])
        assert not kept.topic("frame") and kept.topic("truth") and kept.topic("command"), row["record"]
    # A second call reuses the finished runs: the same metrics, without running them again.
    again = run_study(variants, [1, 2, 3], tmp_path, jobs=2, duration_s=2.0)
    assert again.reused == 4 and len(again.rows) == 6
    assert again.rows[0]["metrics"] == res.rows[0]["metrics"]


@pytest.mark.slow
def test_sweep_grid_and_plots(tmp_path: Path) -> None:
    variants, keys = sweep_variants(PAIR[0], ["nodes.controller.params.k=1:5:4"])
    assert [v.label for v in variants] == ["k=1", "k=5"] and keys == ["nodes.controller.params.k"]
    res = run_study(variants, [1], tmp_path, jobs=2, duration_s=2.0)
    assert all(r["exit_code"] == 0 for r in res.rows)
    write_report(res, "swarmbus sweep ...", sweep_params=keys)
    assert (tmp_path / "figures" / "sweep-error_mean_um-vs-k.png").exists()
    assert {r["settings"]["nodes.controller.params.k"] for r in res.rows} == {1, 5}


def test_sweep_rejects_an_unknown_parameter(tmp_path: Path) -> None:
    variants, _ = sweep_variants(PAIR[0], ["nodes.controller.params.kk=1,2"])
    with pytest.raises(SwarmbusError, match="kk"):
        run_study(variants, [1], tmp_path, duration_s=1.0)


@pytest.mark.slow
def test_cluster_runs_on_a_local_dask_cluster(tmp_path: Path) -> None:
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, host="127.0.0.1", protocol="tcp",
                      dashboard_address=None) as cluster:
        res = run_study(compare_variants(PAIR), [1], tmp_path, duration_s=2.0, cluster=cluster.scheduler_address)
    assert [r["exit_code"] for r in res.rows] == [0, 0]
    for r in res.rows:  # the workers sent the recordings back as bytes
        assert Path(r["record"]).stat().st_size > 1000 and r["metrics"]["error_mean_um"] > 0


def test_statistics() -> None:
    med, lo, hi = median_ci([1.0, 2.0, 3.0, 4.0, 100.0])
    assert med == 3.0 and lo <= med <= hi
    assert median_ci([2.0]) == (2.0, 2.0, 2.0)
    assert all(math.isnan(x) for x in median_ci([]))
    a = {s: float(s) for s in range(1, 11)}
    b = {s: float(s) + 1.0 + 0.01 * s for s in range(1, 11)}
    t = paired_test(a, b)
    assert t.n == 10 and t.median_diff > 1.0 and t.p < 0.01
    assert paired_test(a, dict(a)).p == 1.0
    assert paired_test(a, {42: 1.0}).n == 0


def test_parse_vary() -> None:
    assert parse_vary("a.b=0.5:1.0:0.25") == ("a.b", [0.5, 0.75, 1.0])
    assert parse_vary("a.b=1:3:1") == ("a.b", [1, 2, 3])
    assert parse_vary("x=1,2.5,\"s\"") == ("x", [1, 2.5, "s"])
    for bad in ("novalue", "a=1:2", "a=2:1:1", "a=1:2:0"):
        with pytest.raises(SwarmbusError, match="--vary"):
            parse_vary(bad)


def test_paired_test_treats_floating_point_noise_as_ties():
    from swarmbus.study.runner import paired_test

    same = paired_test({s: 3141.0 for s in range(20)}, {s: 3141.0 + 4.5e-13 * (s % 2) for s in range(20)})
    assert same.p == 1.0 and same.median_diff == 0.0
    shifted = paired_test({s: 1.0 + s for s in range(20)}, {s: 2.0 + s for s in range(20)})
    assert shifted.median_diff == 1.0 and shifted.p < 1e-4
