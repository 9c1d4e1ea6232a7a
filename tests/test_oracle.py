"""The oracle: the least time to track every target, from the simulator's truth; and its place in reports."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from swarmbus_plugins.oracle import least_makespan, true_trajectories
from swarmbus_plugins.oracle.limit import TruthTargets
from swarmbus_plugins.simulator.physics import FIELD_OFF, Setup, Simulation

from swarmbus.analysis.metrics import metrics_of
from swarmbus.config.world_source import open_world
from swarmbus.contract.messages import Swarm, Target, Truth, encode
from swarmbus.record.mcap_file import McapRecorder


def euclid(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.hypot(*(np.asarray(a) - np.asarray(b))))


def static(points: list[tuple[float, float]], radius: float = 0.0) -> TruthTargets:
    xy = np.repeat(np.array(points, float)[None], 2, axis=0)
    return TruthTargets(list(range(len(points))), 1000.0, xy, [radius] * len(points))


def test_the_limit_of_static_targets_is_the_shortest_visiting_order() -> None:
    truth = static([(300.0, 0.0), (100.0, 0.0), (-100.0, 0.0)])
    lim = least_makespan(euclid, (0.0, 0.0), truth, 10.0, 500.0, tol_s=1e-3)
    # Left first then right: 10 + 40 s; right first: 30 + 40 s.
    assert lim.order == [2, 1, 0] and lim.makespan_s == pytest.approx(50.0, abs=0.01)
    assert lim.meetings_s == pytest.approx([10.0, 30.0, 50.0], abs=0.01)
    # Reaching within the radius is enough: every leg is shorter by the radii it joins.
    lim = least_makespan(euclid, (0.0, 0.0), static([(300.0, 0.0), (100.0, 0.0), (-100.0, 0.0)], 10.0), 10.0, 500.0,
                         tol_s=1e-3)
    assert lim.makespan_s == pytest.approx((90.0 + 180.0 + 180.0) / 10.0, abs=0.01)


def test_the_limit_of_a_fleeing_target_is_its_interception() -> None:
    n = 601
    xy = np.stack([100.0 + 5.0 * np.arange(n) * 0.1, np.zeros(n)], axis=1)[:, None, :]
    truth = TruthTargets([7], 0.1, xy, [0.0])
    lim = least_makespan(euclid, (0.0, 0.0), truth, 15.0, 60.0, tol_s=1e-3)
    assert lim.order == [7] and lim.makespan_s == pytest.approx(100.0 / 10.0, abs=0.01)
    assert math.isinf(least_makespan(euclid, (0.0, 0.0), truth, 4.0, 60.0).makespan_s)


def test_the_true_trajectories_are_the_simulators() -> None:
    world = open_world("maze-default")
    sim = Simulation(world, setup=Setup(n_targets=3), seed=11)
    sim.set_drive(FIELD_OFF)
    first = [{"id": t.id, "x_um": t.x_um, "y_um": t.y_um, "vx_um_s": t.vx_um_s, "vy_um_s": t.vy_um_s,
              "radius_um": t.radius_um} for t in sim.targets]
    truth = true_trajectories(world, first, 30.0)
    worst = 0.0
    for k in range(1, 301):
        sim.advance(k * 100_000_000)
        for i, t in enumerate(sim.targets):
            if t.active:
                worst = max(worst, float(np.hypot(*(truth.xy_um[k, i] - (t.x_um, t.y_um)))))
    assert worst < 0.1


def write_run(path: Path, tracked_at_s: float | None) -> None:
    """A recording of a simulated run in the open world: the swarm at (500, 500), one target at rest at
    (1500, 500), tracked at ``tracked_at_s`` (or never)."""
    profile = {"world": {"name": "open"}, "clock": {"mode": "sim", "duration_s": 60.0},
               "nodes": {"sim": {"plugin": "simulator", "params": {"n_targets": 1}}}}
    meta = {"profile": {"path": str(path.parent / "p.toml"), "resolved": json.dumps(profile)}}
    rec = McapRecorder(path, metadata=meta)
    for k in range(0, 401):
        t_ns = k * 100_000_000
        active = tracked_at_s is None or t_ns < tracked_at_s * 1e9
        msg = Truth(stamp_ns=t_ns, swarm=Swarm(stamp_ns=t_ns, x_um=500.0, y_um=500.0, length_um=200.0),
                    targets=[Target(id=0, x_um=1500.0, y_um=500.0, radius_um=104.0, active=active)])
        rec.write("truth", encode(msg), t_ns, t_ns)
    rec.finish()


def test_reports_show_each_runs_time_as_a_ratio_to_the_oracle(tmp_path: Path) -> None:
    write_run(tmp_path / "run.mcap", 30.0)
    _, m = metrics_of(str(tmp_path / "run.mcap"))
    best = (1000.0 - 104.0) / 45.0  # the simulator's default v_max, straight across the open arena
    assert m.metrics["oracle_all_tracked_s"].value == pytest.approx(best, abs=0.1)
    assert m.metrics["oracle_ratio"].value == pytest.approx(30.0 / best, rel=0.01)
    out = subprocess.run([str(Path(sys.executable).with_name("swarmbus")), "report", str(tmp_path / "run.mcap"),
                          "--no-figures"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "the oracle" in out.stdout and f"{30.0 / best:.3f}"[:4] in out.stdout
    # A run that never tracked all targets has the limit but no ratio.
    write_run(tmp_path / "never.mcap", None)
    _, m = metrics_of(str(tmp_path / "never.mcap"))
    assert m.metrics["oracle_all_tracked_s"].value == pytest.approx(best, abs=0.1)
    assert m.metrics["oracle_ratio"].value is None


def test_a_recording_without_truth_gets_a_problem_not_an_error(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "bare.mcap")
    rec.write("swarm", encode(Swarm(stamp_ns=0, x_um=1.0, y_um=2.0)), 0, 0)
    rec.finish()
    _, m = metrics_of(str(tmp_path / "bare.mcap"))
    assert "oracle_ratio" not in m.metrics
    assert any(p.startswith("oracle: needs topic 'truth'") for p in m.problems)
