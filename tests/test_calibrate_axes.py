"""`swarmbus calibrate axes` on the virtual rig, its camera mounted at a rotation and mirror the test chooses."""

from __future__ import annotations

import json
import math
import subprocess

import pytest
from conftest import SWARMBUS

RIG = """
rig = "axes"
seed = {seed}
[clock]
mode = "sim"
step_s = 0.1
[world]
name = "open"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 0
camera_mount_rad = {rotation}
camera_mount_mirrored = {mirrored}
[nodes.detector]
plugin = "blob"
[nodes.controller]
plugin = "sm"
[record]
enabled = false
"""


def calibrate(profile, port: int, *extra: str) -> dict:
    done = subprocess.run([SWARMBUS, "calibrate", "axes", str(profile), "--json", "--port", str(port), *extra],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def angle_error(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


@pytest.mark.slow
@pytest.mark.parametrize(("rotation", "mirrored", "seed"), [(-2.2, True, 3), (0.4, False, 4)])
def test_axes_are_fitted_and_the_fragment_corrects_the_commands(tmp_path, port, rotation, mirrored, seed):
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG.format(seed=seed, rotation=rotation, mirrored=str(mirrored).lower()))
    frag = tmp_path / "axes.toml"
    fit = calibrate(rig, port, "--out", str(frag))
    assert fit["camera_mirrored"] == mirrored and angle_error(fit["camera_rotation_rad"], rotation) < math.radians(5)
    assert fit["directions"] == 8 and fit["residual_rad"] < math.radians(10)
    if not mirrored:
        return  # the correction is checked on the harder, mirrored rig (it would take another calibration run)
    # With the fragment, a direction commanded in the image's frame moves the swarm that way in the image.
    corrected = tmp_path / "corrected.toml"
    corrected.write_text('extends = ["rig.toml", "axes.toml"]\n')
    again = calibrate(corrected, port)
    assert not again["seen_mirrored"] and angle_error(again["seen_rotation_rad"], 0.0) < math.radians(5)
    assert again["camera_mirrored"] == mirrored and angle_error(again["camera_rotation_rad"], rotation) < math.radians(5)


def test_axes_needs_an_actuator_with_a_camera_calibration(tmp_path, port):
    rig = tmp_path / "rig.toml"
    rig.write_text('rig = "x"\n[nodes.detector]\nplugin = "blob"\n')
    done = subprocess.run([SWARMBUS, "calibrate", "axes", str(rig), "--port", str(port)], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2 and "actuator nodes: none" in done.stderr
