"""Which fitted parameter makes a twin miss the predictive check: a one-at-a-time ablation against the truth.

    nice -n 10 .venv/bin/python tools/diagnose_twin.py 2000 2001 [--seeds 24] [--cache DIR] [--reverse]

For each plant seed, the plant's 5-minute identification recording is fitted exactly as
``tools/bench_fit.py --predictive`` does (tests/support/plants: draw_plant, excite for 300 s, identify.fit,
simulator_params, twin_plant). The SM controller then follows the Fig. 7 circle (follow_errors, ``--seeds``
seeds x 80 s, common random numbers) on:

- the true plant and the twin, as the predictive check compares them;
- the twin with ONE parameter (or group) set to its true value ("twin, this one true");
- with ``--reverse``, also the true plant with ONE fitted parameter put in ("plant, this one fitted").

Each row prints the distance-error mean and 95th percentile relative to the true plant's (target +-20 %), so the
parameter whose truth brings the twin back within (or whose fitted value alone pushes the plant out) is the one
that carries the miss. The groups are those the fit trades against each other: the latency; the heading lag
with the turn cap; v_max; the speed exponent; the speed lag; the motion bias; the drift (both axes); the
diffusion (noise_um_sqrt_s); the detection jitter; the mobility std; and two coupled pairs, v_max with the
speed exponent and the diffusion with the mobility std (whose null is built on the diffusion). Fits are cached as JSON in ``--cache``
(the fit is deterministic for a seed; the twin's parameters are derived from them anew), so a re-run only
repeats the closed-loop runs (delete the cache after changing the fit itself). A development tool, not
a test: seeds 2000-2003 are the predictive check's development plants; 5xxx seeds are the fresh sets.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from support.plants import Plant, draw_plant, error_stats, excite, twin_plant  # noqa: E402
from swarmbus_plugins.simulator.identify import FitResult, fit  # noqa: E402
from swarmbus_plugins.simulator.twin import simulator_params  # noqa: E402

#: The ablation's groups: a label and the flat parameter names (as Plant.truth() names them) set together.
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("latency", ("command_latency_s",)),
    ("tau_heading+turn cap", ("tau_heading_s", "max_turn_rate_rad_s")),
    ("v_max", ("v_max_um_s",)),
    ("speed_exponent", ("speed_exponent",)),
    ("tau_speed", ("tau_speed_s",)),
    ("motion_bias", ("motion_bias_rad",)),
    ("drift", ("drift_x_um_s", "drift_y_um_s")),
    ("diffusion", ("noise_um_sqrt_s",)),
    ("jitter", ("detection_jitter_um",)),
    ("mobility_std", ("mobility_std",)),
    # pairs the fit couples: the speed curve, and the noise (the mobility's null is built on the diffusion)
    ("v_max+speed_exponent", ("v_max_um_s", "speed_exponent")),
    ("diffusion+mobility_std", ("noise_um_sqrt_s", "mobility_std")),
)


def flat_of(plant: Plant) -> dict[str, float]:
    """The plant's parameters by the names of Plant.truth() (turn cap 0 = unlimited, as the simulator has it)."""
    return plant.truth()


def plant_of(flat: dict[str, float], base: Plant) -> Plant:
    """A plant with ``flat``'s parameters on ``base``'s model (its known structure: heading noise, gamma_m...)."""
    model = replace(base.model, tau_heading_s=flat["tau_heading_s"], max_turn_rate_rad_s=flat["max_turn_rate_rad_s"],
                    v_max_um_s=flat["v_max_um_s"], speed_exponent=flat["speed_exponent"],
                    tau_speed_s=flat["tau_speed_s"], motion_bias_rad=flat["motion_bias_rad"],
                    drift_um_s=(flat["drift_x_um_s"], flat["drift_y_um_s"]), noise_um_sqrt_s=flat["noise_um_sqrt_s"],
                    mobility_std=flat["mobility_std"])
    return Plant(model, flat["command_latency_s"], flat["detection_jitter_um"])


def fitted_twin(seed: int, minutes: float, cache: Path | None) -> tuple[Plant, Plant, dict]:
    """The true plant, its twin (as bench_fit's predictive_table builds it) and the fit's values/stderr."""
    plant = draw_plant(seed)
    path = cache / f"fit-{seed}-{minutes:g}min.json" if cache else None
    if path is not None and path.exists():
        saved = json.loads(path.read_text())
    else:
        rec = excite(plant, seed, minutes * 60.0)
        c0 = time.process_time()
        r = fit(rec.commands, rec.detections)
        saved = {"values": r.values, "stderr": r.stderr, "fit_cpu_s": time.process_time() - c0}
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(saved, indent=1))
    # the twin's parameters from the fitted values by the current simulator_params (not cached: it may change)
    params = simulator_params(FitResult(saved["values"], saved["stderr"], {}, 0), plant.model)
    twin = twin_plant(saved["values"], params, plant)
    return plant, twin, saved


def diagnose(seed: int, n_seeds: int, minutes: float, cache: Path | None, reverse: bool) -> None:
    runs = range(1, 1 + n_seeds)
    plant, twin, saved = fitted_twin(seed, minutes, cache)
    truth, fitted = flat_of(plant), flat_of(twin)
    t0 = time.process_time()
    rm, rp = error_stats(plant, runs)
    tm, tp = error_stats(twin, runs)

    def rel(m: float, p: float) -> str:
        return f"{m / rm - 1:+6.0%} {p / rp - 1:+6.0%}"

    print(f"plant {seed}: plant mean {rm:.2f} um, p95 {rp:.2f} um; twin {tm:.2f} / {tp:.2f} um ({rel(tm, tp)} "
          f"mean, p95); fit {saved.get('fit_cpu_s', float('nan')):.1f} s CPU", flush=True)
    head = f"  {'parameter':<22} {'true':>16} {'fitted':>16}   {'twin, this true':>15}"
    print(head + (f"   {'plant, this fitted':>18}" if reverse else ""), flush=True)
    for label, names in GROUPS:
        t_txt = "/".join(f"{truth[n]:.3g}" for n in names)
        f_txt = "/".join(f"{fitted[n]:.3g}" for n in names)
        fix = dict(fitted, **{n: truth[n] for n in names})
        line = f"  {label:<22} {t_txt:>16} {f_txt:>16}   {rel(*error_stats(plant_of(fix, plant), runs)):>15}"
        if reverse:
            put = dict(truth, **{n: fitted[n] for n in names})
            line += f"   {rel(*error_stats(plant_of(put, plant), runs)):>18}"
        print(line, flush=True)
    print(f"  ({time.process_time() - t0:.0f} s CPU for the closed-loop runs)", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plants", type=int, nargs="+", help="plant seeds (draw_plant), e.g. 2000 2001")
    ap.add_argument("--seeds", type=int, default=24, help="controller runs per variant (common random numbers)")
    ap.add_argument("--minutes", type=float, default=5.0, help="identification recording length (min)")
    ap.add_argument("--cache", type=Path, default=None, help="folder for the fits (JSON), reused when present")
    ap.add_argument("--reverse", action="store_true", help="also the true plant with one fitted parameter put in")
    args = ap.parse_args(argv)
    for seed in args.plants:
        diagnose(seed, args.seeds, args.minutes, args.cache, args.reverse)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
