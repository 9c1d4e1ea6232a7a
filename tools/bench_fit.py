"""Benchmark of `swarmbus fit`: time to identify the plant from a 5-minute recording (target < 60 s).

    .venv/bin/python tools/bench_fit.py [--minutes 5] [--fresh 5] [--predictive 4]

Cases: one hand-made plant (the paper rig's heading, speed and latency: profiles/rig/paper.toml) and
``--fresh`` plants drawn fresh from tests/support/plants.RANGES with fixed seeds 3000.., reported apart. Each
recording is written to a real MCAP file (command and swarm topics only, as a coil rig records) and timed
through the command's own path: reading the MCAP into arrays (swarmbus.cli.fit.recorded_arrays) and the
simulator's fitter. Prints wall and CPU time per case and the held-out prediction error.

``--predictive N``: the predictive check on N fresh plants (seeds 2000..): a 4-minute identification
recording is fitted, then the SM controller (gains/sm.toml) follows the Fig. 7 circle for 80 s on 12 seeds
on the plant and on its twin (the in-process loop); the distance errors' mean and 95th percentile are
compared (target: within 20 %).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from support.plants import Plant, draw_plant, excite, follow_errors, twin_plant, write_mcap  # noqa: E402
from swarmbus_plugins.simulator.fitter import fit_simulator  # noqa: E402
from swarmbus_plugins.simulator.identify import fit, simulator_params  # noqa: E402
from swarmbus_plugins.simulator.physics import SwarmModel  # noqa: E402

from swarmbus.cli.fit import recorded_arrays  # noqa: E402

BASE_NODES = {"sim": {"plugin": "simulator", "params": {"gamma_m_rad": 1.0}}}


def paper_plant() -> Plant:
    """The hand-made case: the paper rig's plant as far as the fit's model goes."""
    return Plant(replace(SwarmModel(), v_max_um_s=50.0, tau_heading_s=0.3, max_turn_rate_rad_s=0.45,
                         tau_speed_s=0.6, motion_bias_rad=0.06, noise_um_sqrt_s=4.0, heading_noise_rad_sqrt_s=0.1,
                         mobility_std=0.1), 0.15, 3.0)


def one(name: str, plant: Plant, seed: int, minutes: float, folder: Path) -> tuple[float, float]:
    rec = excite(plant, seed, minutes * 60.0)
    run = folder / f"{name}.mcap"
    write_mcap(rec, run)
    w0, c0 = time.perf_counter(), time.process_time()
    commands, swarm = recorded_arrays(run)
    fitted = fit_simulator(commands, swarm, BASE_NODES, {})
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    p = fitted.prediction
    print(f"{name:>12}: {len(swarm['t_s'])} detections, fit {wall:5.1f} s wall ({cpu:5.1f} s CPU); held-out RMS "
          f"{p['one_step_rms_um']:.2f} um one step, {p['horizon_rms_um']:.2f} um over {p['horizon_s']:g} s",
          flush=True)
    return wall, cpu


def predictive(seeds: range) -> None:
    """The twin's distance error against the plant's under the same controller."""
    print("predictive check (SM on the Fig. 7 circle, 12 seeds x 80 s; target: twin within 20 %):")
    for seed in seeds:
        plant = draw_plant(seed)
        rec = excite(plant, seed, 240.0)
        r = fit(rec.commands, rec.detections)
        twin = twin_plant(r.values, simulator_params(r, 1.0), plant)
        real, sim = follow_errors(plant, range(1, 13)), follow_errors(twin, range(1, 13))
        rm, tm = real.mean(), sim.mean()
        rp, tp = np.percentile(real, 95), np.percentile(sim, 95)
        print(f"  plant {seed}: mean {rm:.2f} -> twin {tm:.2f} um ({tm / rm - 1:+.0%}), p95 {rp:.2f} -> {tp:.2f} um "
              f"({tp / rp - 1:+.0%})", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0, help="recording length (min)")
    ap.add_argument("--fresh", type=int, default=5, help="plants drawn fresh (seeds 3000..)")
    ap.add_argument("--predictive", type=int, default=0, help="also run the predictive check on N plants")
    args = ap.parse_args(argv)
    if args.predictive:
        predictive(range(2000, 2000 + args.predictive))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("hand-made:")
        hand = [one("paper-rig", paper_plant(), 1, args.minutes, folder)]
        print(f"fresh (seeds 3000..{3000 + args.fresh - 1}):")
        fresh = [one(f"plant-{s}", draw_plant(s), s, args.minutes, folder) for s in range(3000, 3000 + args.fresh)]
    for label, rows in (("hand-made", hand), ("fresh", fresh)):
        walls, cpus = np.array([w for w, _ in rows]), np.array([c for _, c in rows])
        print(f"{label}: fit time of a {args.minutes:g}-minute recording: median {np.median(walls):.1f} s, max "
              f"{walls.max():.1f} s wall; median {np.median(cpus):.1f} s, max {cpus.max():.1f} s CPU (target < 60 s; "
              f"the wall time counts only on an otherwise idle machine)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
