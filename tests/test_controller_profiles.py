"""The Fig. 7 A/B profiles and the tuner: the pair differs in the controller alone, tuned by one procedure."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from swarmbus_plugins.controllers import tuning

from swarmbus.config.profile import load_profile

ROOT = Path(__file__).resolve().parents[1]
AB = ROOT / "profiles" / "ab"
sys.path.insert(0, str(ROOT / "tools"))

from tune_controllers import study_from_profile  # noqa: E402


@pytest.mark.parametrize("pair", ["circle", "circle-robust"])
def test_the_circle_pair_differs_only_in_the_controller(pair: str) -> None:
    sm, pid = load_profile(AB / f"{pair}-sm.toml"), load_profile(AB / f"{pair}-pid.toml")
    assert sm.clock["mode"] == pid.clock["mode"] == "sim"
    assert sm.data["world"] == pid.data["world"] == {"name": "open"}
    assert sm.nodes["controller"].plugin == "sm" and pid.nodes["controller"].plugin == "pid"
    for name in ("sim", "detector", "path"):
        assert sm.nodes[name] == pid.nodes[name]
    tuned = {g.name for space in tuning.SPACES.values() for g in space}
    shared = (set(sm.nodes["controller"].params) & set(pid.nodes["controller"].params)) - tuned
    assert {"lambda_um", "e_far_um", "c_d", "gamma_m_rad", "pitch_law", "integral_limit_um_s"} <= shared
    for key in shared:
        assert sm.nodes["controller"].params[key] == pid.nodes["controller"].params[key]
    for spec, plugin in ((sm, "sm"), (pid, "pid")):
        assert {g.name for g in tuning.SPACES[plugin]} <= set(spec.nodes["controller"].params)


def test_the_tuner_simulates_the_base_profile_and_spends_the_same_budget() -> None:
    study = study_from_profile(AB / "circle-base.toml", duration_s=15.0, max_weight=0.25)
    assert study.start_um == (1500.0, 1000.0)
    assert np.allclose(np.hypot(study.path_um[:, 0] - 1500.0, study.path_um[:, 1] - 1500.0), 500.0)
    assert study.rig.model.drift_um_s == (8.0, 4.0)
    assert study.shared["lambda_um"] == 5.0
    results = {p: tuning.tune(p, study, [1], n_global=4, n_local=3) for p in ("sm", "pid")}
    for plugin, res in results.items():
        assert len(res.history) == 7
        assert res.score.cost == min(c for _, c in res.history)
        assert math.isfinite(res.score.cost)
        assert set(res.gains) == {g.name for g in tuning.SPACES[plugin]}


def test_the_tuner_loop_gives_the_errors_the_profile_nodes_give() -> None:
    """The nodes of circle-sm.toml, chained as the sim clock runs them, and the tuner's loop: the same run."""
    from swarmbus_plugins.controllers import loop
    from swarmbus_plugins.controllers.nodes import SMController, law_of
    from swarmbus_plugins.detectors.truth import TruthDetector
    from swarmbus_plugins.paths.fixed import FixedPath
    from swarmbus_plugins.simulator.node import Simulator

    from swarmbus.contract.testing import make_plugin

    prof = load_profile(AB / "circle-sm.toml")
    study = study_from_profile(AB / "circle-base.toml", duration_s=20.0, max_weight=0.25)
    assert study.rig.latency_s == prof.nodes["sim"].params["command_latency_s"] > 0
    assert study.rig.detect_noise_um == prof.nodes["detector"].params["noise_um"] > 0
    seed, world = 7, study.world
    sim, sim_node = make_plugin(Simulator, {**prof.nodes["sim"].params, "camera_fps": 0.0}, world=world, seed=seed)
    det, det_node = make_plugin(TruthDetector, prof.nodes["detector"].params, seed=seed)
    path, path_node = make_plugin(FixedPath, prof.nodes["path"].params, world=world, seed=seed)
    ctl, ctl_node = make_plugin(SMController, prof.nodes["controller"].params, seed=seed)
    true_xy, command = [], None
    for k in range(201):
        now = k * 100_000_000
        for node in (sim_node, det_node, path_node, ctl_node):
            node.time_ns = now
        if command is not None:  # the actuator hears a command at its next tick, before it integrates
            sim.on_message("command", command)
        sim.on_tick(now)
        if k % 10 == 0:
            path.on_tick(now)
            ctl.on_message("path", path_node.last("path"))
        truth = sim_node.last("truth")
        true_xy.append((truth.swarm.x_um, truth.swarm.y_um))
        det.on_message("truth", truth)
        ctl.on_message("swarm", det_node.last("swarm"))
        command = ctl_node.last("command")
    law, shaping, tau = law_of("sm", prof.nodes["controller"].params)
    r = loop.run(law, shaping, study.path_um, seed=seed, duration_s=20.0, rig=study.rig, world=world,
                 derivative_tau_s=tau, start_um=study.start_um, start_heading_rad=study.start_heading_rad)
    assert np.array_equal(r.xy_um, np.array(true_xy))


def test_the_robustness_pair_runs_the_tuned_gains_on_a_slower_turning_swarm() -> None:
    for plugin in ("sm", "pid"):
        nominal, robust = load_profile(AB / f"circle-{plugin}.toml"), load_profile(AB / f"circle-robust-{plugin}.toml")
        assert robust.nodes["controller"] == nominal.nodes["controller"]
        assert nominal.nodes["sim"].params.get("max_turn_rate_rad_s", 0.0) == 0.0
        assert robust.nodes["sim"].params["max_turn_rate_rad_s"] == 0.6
