"""The twin end to end on rendered rigs: identify, fit, and the closed loop of plant and twin compared.

    .venv/bin/python tools/bench_twin.py [--variants 3] [--first-variant 101] [--seeds 3] [--duration 240]

tools/bench_fit.py checks the fit on plants of the fit's own model, detected at their reference point. Here
the plant is the paper rig (profiles/rig/paper.toml, hand-made) and perturbed paper rigs drawn fresh with
tools/paper_rig_variant.py (seeds ``--first-variant``.., spread 0.3: every plant value, the known structure
too, off by up to 30 %), seen by the blob detector on rendered frames, as a camera sees a ribbon. Per case:

1. ``swarmbus up profiles/rig/identify.toml`` on the case's plant, 300 s, recorded;
2. ``swarmbus fit`` with ``--base profiles/ab/paper-fig8-sm.toml``: the nominal paper rig, so on a variant
   the structure the fit takes as known (slip, flows, shape, heading noise) is off as a lab's guess would be;
3. ``swarmbus compare`` of the plant's Fig. 8 profile and the twin, ``--seeds`` seeds x ``--duration`` s.

Prints, per case, the distance error's mean and 95th percentile (each run's, averaged over the seeds; truth
and from the detections) of plant and twin and the twin's relative difference (target: within 20 %), and the
fitted latency, v_max, diffusion and mobility std beside the plant's. Work goes to ``--out`` (reused).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

from paper_rig_variant import variant  # noqa: E402

SWARMBUS = str(Path(sys.executable).parent / "swarmbus")
PLANT_BASE = ROOT / "profiles" / "ab" / "paper-fig8-sm.toml"
IDENTIFY = ROOT / "profiles" / "rig" / "identify.toml"
METRICS = (("error_mean_um", "mean (truth)"), ("error_p95_um", "p95 (truth)"),
           ("error_detected_mean_um", "mean (detected)"), ("error_detected_p95_um", "p95 (detected)"))
SHOWN = ("command_latency_s", "v_max_um_s", "noise_um_sqrt_s", "mobility_std", "heading_noise_rad_sqrt_s", "slip_max_um_s",
         "end_exchange_um")


def _layer(values: dict[str, object]) -> str:
    return "[nodes.sim.params]\n" + "".join(f"{k} = {v!r}\n" for k, v in values.items())


def _run(args: list[str], log: Path) -> None:
    with log.open("w") as out:
        done = subprocess.run(args, stdout=out, stderr=subprocess.STDOUT, check=False)
    if done.returncode:
        raise SystemExit(f"{' '.join(args)} failed (exit {done.returncode}); see {log}")


def case(name: str, values: dict[str, object], folder: Path, seeds: int, duration: float, port: int) -> dict:
    """Identify, fit and compare one plant; returns the plant's and the twin's metrics and the fit."""
    folder.mkdir(parents=True, exist_ok=True)
    plant = folder / "plant.toml"
    plant.write_text(f'extends = "{PLANT_BASE}"\ndescription = "bench_twin: {name}"\n\n{_layer(values)}')
    ident = folder / "identify.toml"
    ident.write_text(f'extends = "{IDENTIFY}"\n\n{_layer(values)}')
    rec, twin = folder / "identify.mcap", folder / "twin.toml"
    t0 = time.perf_counter()
    if not rec.exists():
        _run([SWARMBUS, "up", str(ident), "--duration", "300", "--record", str(rec), "--port", str(port)],
             folder / "identify.log")
    t1 = time.perf_counter()
    _run([SWARMBUS, "fit", str(rec), "--base", str(PLANT_BASE), "--out", str(twin)], folder / "fit.log")
    t2 = time.perf_counter()
    _run([SWARMBUS, "compare", str(plant), str(twin), "--seeds", str(seeds), "--duration", str(duration),
          "--jobs", "1", "--out", str(folder / "study")], folder / "compare.log")
    rows = list(csv.DictReader((folder / "study" / "runs.csv").open()))
    out: dict = {"fit_s": t2 - t1, "identify_s": t1 - t0}
    for variant_name in ("plant", "twin"):
        mine = [r for r in rows if r["variant"] == variant_name]
        out[variant_name] = {m: sum(float(r[m]) for r in mine) / len(mine) for m, _ in METRICS}
    fitted = tomllib.loads(twin.read_text())["nodes"]["sim"]["params"]
    nominal = tomllib.loads((ROOT / "profiles" / "rig" / "paper.toml").read_text())["nodes"]["sim"]["params"]
    out["fit"] = {k: (fitted.get(k), values.get(k, nominal.get(k))) for k in SHOWN}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=3, help="perturbed paper rigs drawn fresh")
    ap.add_argument("--first-variant", type=int, default=101, help="the first variant's seed")
    ap.add_argument("--no-paper", action="store_true", help="skip the hand-made case (the paper rig itself)")
    ap.add_argument("--seeds", type=int, default=3, help="closed-loop runs per plant and twin")
    ap.add_argument("--duration", type=float, default=240.0, help="simulated seconds per closed-loop run")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_twin"))
    args = ap.parse_args(argv)
    cases = [] if args.no_paper else [("paper rig (hand-made)", {})]
    cases += [(f"variant {s} (fresh)", variant(s, 0.3))
              for s in range(args.first_variant, args.first_variant + args.variants)]
    within = 0
    for i, (name, values) in enumerate(cases):
        folder = args.out / name.split(" (")[0].replace(" ", "-")
        r = case(name, values, folder, args.seeds, args.duration, 7900 + 10 * i)
        diffs = {m: r["twin"][m] / r["plant"][m] - 1.0 for m, _ in METRICS}
        ok = abs(diffs["error_mean_um"]) <= 0.2 and abs(diffs["error_p95_um"]) <= 0.2
        within += ok
        print(f"{name}: fit {r['fit_s']:.0f} s wall (identification run {r['identify_s']:.0f} s)", flush=True)
        for m, label in METRICS:
            print(f"  error {label:<16} plant {r['plant'][m]:7.2f} um  twin {r['twin'][m]:7.2f} um  "
                  f"({diffs[m]:+.0%})")
        print("  fitted / plant: " + ", ".join(f"{k} {f} / {t}" for k, (f, t) in r["fit"].items()))
        print(f"  truth mean and p95 within 20 %: {'yes' if ok else 'no'}", flush=True)
    print(f"{within} of {len(cases)} cases within 20 % on the truth error's mean and p95")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
