"""Plant identification (`swarmbus fit`): parameter recovery on random plants, the command line end to end on
real MCAP files, and its errors on recordings it cannot use. The predictive check (the twin's distance error
under the same controller) is tools/bench_fit.py --predictive: it does not hold within 20 % (docs/twin.md).

The plants are drawn fresh (seeds 2000-2019) within tests/support/plants.RANGES; the fit was developed on
seeds 1000-1019. Tolerances (docs/twin.md, "Proof that fitting works") are stated per identifiable quantity:
lags in series (latency, heading lag, turn cap; latency and speed lag) are recovered as the responses they
make, each alone less well, and the speed scale as v_max times the plant's mean mobility over the fitted part
(a recording cannot tell a slow swarm from a fast one on a slow day).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from support.plants import draw_plant, excite, write_mcap
from swarmbus_plugins.simulator.identify import Commands, fit

from swarmbus.config.profile import load_raw
from swarmbus.contract.errors import SwarmbusError

ROOT = Path(__file__).resolve().parents[1]
SWARMBUS = str(Path(sys.executable).parent / "swarmbus")
FRESH = range(2000, 2020)


def turn_time_s(tau_s: float, rate_rad_s: float, latency_s: float, turn_rad: float = math.pi / 2) -> float:
    """Time from a command to 90 % of a turn of ``turn_rad`` (latency, lag and rate cap in series)."""
    rate = math.inf if rate_rad_s <= 0 else rate_rad_s
    h, t, dt = 0.0, latency_s, 0.002
    while h < 0.9 * turn_rad and t < 60.0:
        h += max(-rate * dt, min(rate * dt, (turn_rad - h) * (1.0 - math.exp(-dt / tau_s))))
        t += dt
    return t


@pytest.fixture(scope="module")
def recoveries():
    out = []
    for seed in FRESH:
        plant = draw_plant(seed)
        rec = excite(plant, seed, 150.0)
        result = fit(rec.commands, rec.detections)
        out.append((plant, rec, result))
    return out


@pytest.mark.timeout(3600)  # 20 fits: a few minutes on an idle machine, many more on a busy one
def test_parameters_are_recovered_on_20_fresh_random_plants(recoveries):
    failures = []
    for plant, rec, r in recoveries:
        t, f, se = plant.truth(), r.values, r.stderr
        turn = f["max_turn_rate_rad_s"] if f["max_turn_rate_rad_s"] < 6.0 else 0.0
        mob_mean = float(rec.mobility[: int(0.75 * len(rec.mobility))].mean())
        checks = {
            "v_max x mean mobility (rel 12 %)": abs(f["v_max_um_s"] / (t["v_max_um_s"] * mob_mean) - 1) <= 0.12,
            "speed_exponent (+-0.2)": abs(f["speed_exponent"] - t["speed_exponent"]) <= 0.2,
            "latency + tau_speed (rel 20 %)": abs((f["command_latency_s"] + f["tau_speed_s"])
                                                   / (t["command_latency_s"] + t["tau_speed_s"]) - 1) <= 0.2,
            "right-angle turn time (rel 25 %)": abs(
                turn_time_s(f["tau_heading_s"], turn, f["command_latency_s"])
                / turn_time_s(t["tau_heading_s"], t["max_turn_rate_rad_s"], t["command_latency_s"]) - 1) <= 0.25,
            "command_latency_s (+-0.15 s)": abs(f["command_latency_s"] - t["command_latency_s"]) <= 0.15,
            "motion_bias_rad (+-0.08)": abs(f["motion_bias_rad"] - t["motion_bias_rad"]) <= 0.08,
            "drift (+-2 um/s per axis)": max(abs(f["drift_x_um_s"] - t["drift_x_um_s"]),
                                             abs(f["drift_y_um_s"] - t["drift_y_um_s"])) <= 2.0,
            "detection_jitter_um (rel 12 %)": abs(f["detection_jitter_um"] / t["detection_jitter_um"] - 1) <= 0.12,
            "noise_um_sqrt_s (3 stderr + 0.5)": abs(f["noise_um_sqrt_s"] - t["noise_um_sqrt_s"])
            <= 3 * se["noise_um_sqrt_s"] + 0.5,
            "mobility_std (3 stderr + 0.02)": abs(f["mobility_std"] - t["mobility_std"])
            <= 3 * se["mobility_std"] + 0.02,
        }
        failures += [f"plant {plant}: {name}" for name, ok in checks.items() if not ok]
        assert all(np.isfinite(v) and v >= 0 for v in se.values())
    assert not failures, "\n".join(failures)


def test_the_fit_predicts_the_held_out_part_better_than_constant_velocity(recoveries):
    for _, _, r in recoveries:
        p = r.prediction
        assert p["one_step_rms_um"] < p["one_step_baseline_rms_um"]
        assert p["horizon_rms_um"] < 0.5 * p["horizon_baseline_rms_um"]


def test_too_little_excitation_is_refused_with_what_to_record():
    plant = draw_plant(5)
    rec = excite(plant, 5, 100.0)
    c = rec.commands
    flat = Commands(c.t_s, np.full_like(c.alpha_rad, 0.3), np.full_like(c.gamma_rad, 0.5), c.enabled)
    with pytest.raises(SwarmbusError, match="too little excitation.*direction.*pitch.*identify.toml"):
        fit(flat, rec.detections)


def _fit_cli(run: Path, out: Path, base: str = "profiles/ab/paper-fig8-sm.toml") -> subprocess.CompletedProcess:
    return subprocess.run([SWARMBUS, "fit", str(run), "--base", base, "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_fit_on_a_coil_rigs_recording_writes_a_twin_profile_that_extends_the_base(tmp_path):
    plant = draw_plant(7)
    rec = excite(plant, 7, 150.0)
    run = tmp_path / "coil-rig.mcap"
    write_mcap(rec, run)  # command and swarm only: no truth, no frames, as from a coil rig
    out = tmp_path / "twin.toml"
    done = _fit_cli(run, out)
    assert done.returncode == 0, done.stderr
    assert "command_latency_s" in done.stdout and "held-out prediction RMS" in done.stdout
    twin = load_raw(out)
    params = twin["nodes"]["sim"]["params"]
    assert params["v_max_um_s"] == pytest.approx(plant.model.v_max_um_s * rec.mobility[:800].mean(), rel=0.15)
    assert twin["nodes"]["controller"]["plugin"] == "sm"  # extends the base
    assert params["n_targets"] == 3  # the base's own simulator params stay


@pytest.mark.parametrize("topics, missing", [(("swarm",), "no 'command' topic"), (("command",), "no 'swarm' topic")])
def test_fit_refuses_a_recording_without_a_needed_topic(tmp_path, topics, missing):
    rec = excite(draw_plant(3), 3, 20.0)
    run = tmp_path / "partial.mcap"
    write_mcap(rec, run, topics)
    done = _fit_cli(run, tmp_path / "twin.toml")
    assert done.returncode == 2
    assert missing in done.stderr and "identify.toml" in done.stderr and "Traceback" not in done.stderr
    assert not (tmp_path / "twin.toml").exists()


def test_fit_refuses_a_short_recording_with_a_clear_sentence(tmp_path):
    rec = excite(draw_plant(3), 3, 20.0)
    run = tmp_path / "short.mcap"
    write_mcap(rec, run)
    done = _fit_cli(run, tmp_path / "twin.toml")
    assert done.returncode == 2 and "too little excitation" in done.stderr and "Traceback" not in done.stderr
