"""The Fig. 7 A/B profiles and the tuner: the pair differs in the controller alone, tuned by one procedure."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from swarmbus_plugins.controllers import tuning

from swarmbus.profile import load_profile

ROOT = Path(__file__).resolve().parents[1]
AB = ROOT / "profiles" / "ab"
sys.path.insert(0, str(ROOT / "tools"))

from tune_controllers import study_from_profile  # noqa: E402


def test_the_circle_pair_differs_only_in_the_controller() -> None:
    sm, pid = load_profile(AB / "circle-sm.toml"), load_profile(AB / "circle-pid.toml")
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
