"""The truth detector's detection noise: its size, its seed, and exact pass-through without it."""

from __future__ import annotations

import math

import numpy as np
from swarmbus_plugins.detectors.truth import TruthDetector

from swarmbus.config.registry import registry
from swarmbus.contract.messages import Swarm, Target, Truth
from swarmbus.contract.testing import make_plugin


def _truth(k: int, lost: bool = False) -> Truth:
    return Truth(stamp_ns=k, source="sim", seq=k,
                 swarm=Swarm(stamp_ns=k, x_um=100.0, y_um=200.0, heading_rad=3.1, length_um=200.0, lost=lost),
                 targets=[Target(id=0, x_um=50.0, y_um=60.0, radius_um=104.0)])


def _detect(params: dict, seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    plugin, node = make_plugin(TruthDetector, params, seed=seed)
    swarms, targets = [], []
    for k in range(n):
        plugin.on_message("truth", _truth(k))
        s, t = node.last("swarm"), node.last("targets").targets[0]
        swarms.append((s.x_um, s.y_um, s.heading_rad))
        targets.append((t.x_um, t.y_um))
    return np.array(swarms), np.array(targets)


def test_noise_has_the_documented_size_and_keeps_headings_wrapped() -> None:
    s, t = _detect({"noise_um": 3.0, "heading_noise_rad": 0.05}, seed=1, n=2000)
    assert np.allclose(s[:, :2].mean(axis=0), (100.0, 200.0), atol=0.3)
    assert np.allclose(s[:, :2].std(axis=0), 3.0, rtol=0.1)
    assert np.allclose(t.std(axis=0), 3.0, rtol=0.1)
    dh = (s[:, 2] - 3.1 + math.pi) % (2 * math.pi) - math.pi
    assert abs(dh.std() - 0.05) < 0.005
    assert np.all((s[:, 2] >= -math.pi) & (s[:, 2] < math.pi))  # 3.1 + noise wraps past pi


def test_same_seed_same_errors_other_seed_other_errors() -> None:
    a, _ = _detect({"noise_um": 3.0}, seed=4, n=20)
    b, _ = _detect({"noise_um": 3.0}, seed=4, n=20)
    c, _ = _detect({"noise_um": 3.0}, seed=5, n=20)
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_without_noise_the_truth_passes_exactly_and_a_lost_swarm_stays_put() -> None:
    s, t = _detect({}, seed=1, n=5)
    assert np.all(s == (100.0, 200.0, 3.1)) and np.all(t == (50.0, 60.0))
    plugin, node = make_plugin(TruthDetector, {"noise_um": 3.0}, seed=1)
    plugin.on_message("truth", _truth(0, lost=True))
    lost = node.last("swarm")
    assert lost.lost and (lost.x_um, lost.y_um) == (100.0, 200.0)


def test_params_are_documented() -> None:
    info = registry().plugin("truth")
    assert {p.name for p in info.params()} == {"noise_um", "heading_noise_rad"}
    for p in info.params():
        assert p.doc and p.name in info.cls.__doc__
