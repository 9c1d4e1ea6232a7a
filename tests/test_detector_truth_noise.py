"""The truth detector's detection noise: its size, its seed, and exact pass-through without it."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from swarmbus_plugins.detectors.truth import TruthDetector

from swarmbus.config.registry import registry
from swarmbus.contract.messages import Swarm, Target, Truth
from swarmbus.contract.testing import make_plugin

ROOT = Path(__file__).resolve().parents[1]
SWARMBUS = str(Path(sys.executable).parent / "swarmbus")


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
    assert {p.name for p in info.params()} == {"noise_um", "heading_noise_rad", "dropped_share", "glitch_share",
                                               "glitch_um"}
    for p in info.params():
        assert p.doc and p.name in info.cls.__doc__


def test_faults_drop_frames_and_put_glitches_off_the_swarm_at_their_shares() -> None:
    """A twin's detector with a rig's faults (``swarmbus fit`` measures them): 30 % of the frames get no message
    at all, 10 % of the swarm detections land 0.5-1.5 times glitch_um off, and every other detection has the
    error it has without faults (their draws are a stream of their own)."""
    n = 4000
    clean, _ = _detect({"noise_um": 3.0}, seed=7, n=n)
    plugin, node = make_plugin(TruthDetector, {"noise_um": 3.0, "dropped_share": 0.3, "glitch_share": 0.1,
                                               "glitch_um": 100.0}, seed=7)
    published = []
    for k in range(n):
        before = len(node.published)
        plugin.on_message("truth", _truth(k))
        if len(node.published) > before:
            s = node.last("swarm")
            published.append((k, s.x_um, s.y_um))
    assert len(node.published) == 2 * len(published)  # a dropped frame has neither swarm nor targets
    k, x, y = np.array(published).T
    assert abs(len(k) / n - 0.7) < 0.03
    off = np.hypot(x - clean[k.astype(int), 0], y - clean[k.astype(int), 1])
    glitched = off > 0
    assert abs(glitched.mean() - 0.1) < 0.02
    assert np.all((off[glitched] >= 50.0) & (off[glitched] <= 150.0))


def test_a_twins_detector_with_a_rigs_faults_drops_and_glitches_over_the_bus(tmp_path) -> None:
    """`swarmbus up` of the circle study with its truth detector given a rig's faults: in the recording, 40 % of
    the truth frames have no swarm detection, and 10 % of the rest lie 50-150 um off the truth."""
    profile = tmp_path / "faulty.toml"
    profile.write_text(f'extends = "{ROOT / "profiles" / "ab" / "circle-sm.toml"}"\n\n[nodes.detector.params]\n'
                       f"dropped_share = 0.4\nglitch_share = 0.1\nglitch_um = 100.0\n")
    run = tmp_path / "faulty.mcap"
    done = subprocess.run([SWARMBUS, "up", str(profile), "--duration", "30", "--record", str(run)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    truth, seen = {}, {}
    with run.open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=["truth", "swarm"]):
            data = json.loads(message.data)
            if channel.topic == "truth":
                truth[data["stamp_ns"]] = (data["swarm"]["x_um"], data["swarm"]["y_um"])
            else:
                seen[data["stamp_ns"]] = (data["x_um"], data["y_um"])
    assert len(truth) > 200 and set(seen) <= set(truth)
    assert abs(len(seen) / len(truth) - 0.6) < 0.1
    off = np.array([math.dist(seen[k], truth[k]) for k in seen])
    assert abs(np.mean(off > 40.0) - 0.1) < 0.05
    assert np.all(off[off > 40.0] < 170.0)
