"""Calibration measurements on synthetic targets drawn from a seeded generator, and the coil and axes fits."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from swarmbus.contract.errors import SwarmbusError
from swarmbus.rig.calibration import axes_fit, coil_fit, grid_scale


def target_image(kind: str, period_px: float, angle_rad: float, noise: float, seed: int,
                 shape: tuple[int, int] = (480, 640)) -> np.ndarray:
    """A blurred, noisy image of a calibration target: 'lines' (a stage micrometer), 'grid' or 'dots'."""
    rows, cols = shape
    yy, xx = np.mgrid[0:rows, 0:cols].astype(float)
    u = (xx * math.cos(angle_rad) - yy * math.sin(angle_rad)) / period_px
    v = (xx * math.sin(angle_rad) + yy * math.cos(angle_rad)) / period_px
    du, dv = np.abs(u - np.round(u)), np.abs(v - np.round(v))
    if kind == "lines":
        dark = du < 0.08
    elif kind == "grid":
        dark = (du < 0.06) | (dv < 0.06)
    else:
        dark = np.hypot(du, dv) < 0.2
    img = np.where(dark, 60.0, 200.0)
    img = cv2.GaussianBlur(img, (0, 0), 1.2)
    img += np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", range(8))
def test_scale_is_recovered_on_generated_targets(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    kind = ("lines", "grid", "dots")[seed % 3]
    period = float(rng.uniform(12, 40))
    angle = float(rng.uniform(-0.6, 0.6))
    pitch_um = 50.0
    fit = grid_scale(target_image(kind, period, angle, float(rng.uniform(2, 12)), seed), pitch_um)
    truth = pitch_um / period
    assert abs(fit.um_per_px - truth) / truth < 0.005, (kind, period, fit)
    assert fit.uncertainty_um_per_px < 0.01 * truth
    # The rulings' normal, as an angle with y up, modulo the half turn a line pattern cannot tell apart.
    err = (fit.angle_rad - angle) % (math.pi / 2 if kind != "lines" else math.pi)
    assert min(err, (math.pi / 2 if kind != "lines" else math.pi) - err) < 0.02
    assert (fit.period2_px is None) == (kind == "lines")


def test_scale_refuses_what_it_cannot_measure() -> None:
    with pytest.raises(SwarmbusError, match="fewer than four periods"):
        grid_scale(target_image("lines", 200.0, 0.0, 2.0, 0), 50.0)
    with pytest.raises(SwarmbusError, match="positive number"):
        grid_scale(target_image("lines", 20.0, 0.0, 2.0, 0), float("nan"))


def test_coil_fit_gives_slope_offset_and_nonlinearity() -> None:
    rng = np.random.default_rng(5)
    currents = np.linspace(-4, 4, 9)
    fields = 2.5 * currents + 0.3 + rng.normal(0, 0.02, currents.size)
    fit = coil_fit(currents, fields, "x")
    assert abs(fit.mT_per_A - 2.5) < 3 * fit.mT_per_A_std + 1e-3 and fit.mT_per_A_std < 0.01
    assert abs(fit.offset_mT - 0.3) < 0.05 and fit.nonlinearity_pct < 1.0
    saturating = coil_fit(currents, 2.5 * currents - 0.02 * currents**3, "y")
    assert saturating.nonlinearity_pct > 2.0
    with pytest.raises(SwarmbusError, match="three readings"):
        coil_fit([1.0, 1.0], [2.0, 2.0], "z")


@pytest.mark.parametrize(("rotation", "mirrored"), [(0.0, False), (0.7, False), (-2.0, True), (3.0, True)])
def test_axes_fit_recovers_rotation_and_mirror(rotation: float, mirrored: bool) -> None:
    rng = np.random.default_rng(7)
    commanded = np.deg2rad([0, 180, 90, 270, 45, 225])
    seen = rotation + np.where(mirrored, -commanded, commanded) + rng.normal(0, 0.05, commanded.size)
    fit = axes_fit(commanded, np.stack([np.cos(seen), np.sin(seen)], axis=1) * 80.0)
    assert fit.mirrored == mirrored
    assert abs(math.remainder(fit.rotation_rad - rotation, 2 * math.pi)) < 0.06 and fit.residual_rad < 0.1
    with pytest.raises(SwarmbusError, match="fewer than three"):
        axes_fit([0.0, 0.0], [[1.0, 0.0], [1.0, 0.0]])


def test_calibrate_scale_writes_a_fragment_the_rig_profile_extends(tmp_path) -> None:
    import subprocess

    from conftest import SWARMBUS

    from swarmbus.config.profile import load_profile

    image = tmp_path / "grid.png"
    cv2.imwrite(str(image), target_image("dots", 25.0, 0.1, 5.0, 3))
    frag = tmp_path / "scale.toml"
    done = subprocess.run([SWARMBUS, "calibrate", "scale", str(image), "--pitch-um", "40", "--out", str(frag),
                           "--json"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert abs(json.loads(done.stdout)["um_per_px"] - 1.6) < 0.008
    rig = tmp_path / "rig.toml"
    rig.write_text('extends = ["scale.toml"]\nrig = "r"\n[nodes.detector]\nplugin = "blob"\n')
    assert abs(load_profile(rig).nodes["detector"].params["um_per_px"] - 1.6) < 0.008
    bad = subprocess.run([SWARMBUS, "calibrate", "scale", str(tmp_path / "rig.toml"), "--pitch-um", "40"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "not an image" in bad.stderr and "Traceback" not in bad.stderr


def test_guided_coil_calibration_steps_the_driver_and_fits(tmp_path) -> None:
    """The driver's dry-run backend logs what it was told; the person's answers come on stdin."""
    import subprocess

    from conftest import SWARMBUS

    log = tmp_path / "currents.csv"
    profile = tmp_path / "rig.toml"
    profile.write_text(f'rig = "r"\n[nodes.coil]\nplugin = "coil"\n[nodes.coil.params]\ndry_run_log = "{log}"\n'
                       f'max_current_A = [3.0, 3.0, 3.0]\n')
    gains = {"x": 2.0, "y": 2.2, "z": 1.8}
    answers = "".join(f"{gains[a] * i + 0.01:.4f}\n" for a in "xyz" for i in (-2.0, 0.0, 2.0))
    readings = tmp_path / "readings.csv"
    done = subprocess.run([SWARMBUS, "calibrate", "coil", str(readings), "--guided", str(profile), "--currents",
                           "-2,0,2", "--json"], input=answers, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr + done.stdout
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert [round(a["mT_per_A"], 3) for a in result["axes"]] == [2.0, 2.2, 1.8]
    written = [tuple(float(v) for v in line.split(",")) for line in log.read_text().split()]
    assert (2.0, 0.0, 0.0) in written and (0.0, -2.0, 0.0) in written and written[-1] == (0.0, 0.0, 0.0)
    too_much = subprocess.run([SWARMBUS, "calibrate", "coil", str(readings), "--guided", str(profile), "--currents",
                               "-5,0,5"], input=answers, capture_output=True, text=True, timeout=60)
    assert too_much.returncode == 2 and "within max_current_A" in too_much.stderr
