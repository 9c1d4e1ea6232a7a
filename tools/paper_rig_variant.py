"""Draw a perturbed paper rig: every plant value of profiles/rig/paper.toml scaled by a seeded random factor.

    .venv/bin/python tools/paper_rig_variant.py [--seed 16] [--spread 0.3] > profiles/ab/paper-variant-plant.toml

A plant the gains were not tuned on and the rig was not calibrated on, for the paper-rig studies' out-of-sample
check (docs/studies.md): each value listed in ``PERTURBED`` is multiplied by a factor drawn uniformly in
[1 - spread, 1 + spread] from ``numpy.random.default_rng(seed)``, in the order listed, so a seed always gives
the same plant. Prints a profile layer that studies extend after the paper rig.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "profiles" / "rig" / "paper.toml"

#: The plant values perturbed, in draw order (the shape and the flow's geometry stay).
PERTURBED = ("command_latency_s", "tau_heading_s", "max_turn_rate_rad_s", "turn_deadband_rad",
             "alignment_speed_loss", "v_max_um_s", "tau_speed_s", "mobility_std", "mobility_patch_std",
             "slip_max_um_s", "slip_tau_s", "motion_bias_rad", "noise_um_sqrt_s", "heading_noise_rad_sqrt_s",
             "drift_um_s", "swirl_um_s", "end_exchange_um")


def variant(seed: int, spread: float) -> dict[str, object]:
    """The perturbed values (see the module docstring)."""
    params = tomllib.loads(PAPER.read_text())["nodes"]["sim"]["params"]
    rng = np.random.default_rng(seed)
    out: dict[str, object] = {}
    for key in PERTURBED:
        value = params[key]
        if isinstance(value, list):
            out[key] = [round(float(v) * float(rng.uniform(1 - spread, 1 + spread)), 4) for v in value]
        else:
            out[key] = round(min(float(value) * float(rng.uniform(1 - spread, 1 + spread)),
                                 1.0 if key == "alignment_speed_loss" else float("inf")), 4)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--spread", type=float, default=0.3, help="largest relative change of a value")
    args = ap.parse_args(argv)
    values = variant(args.seed, args.spread)
    print(f"# The paper rig perturbed: tools/paper_rig_variant.py --seed {args.seed} --spread {args.spread:g} (every")
    print("# value below is profiles/rig/paper.toml's times a seeded factor within +-" f"{args.spread:.0%}).")
    print("# Extended after the paper rig; neither the rig's calibration nor the gains' tuning saw this plant.")
    print('description = "a perturbed paper rig (out-of-sample plant for the paper-rig studies)"')
    print()
    print("[nodes.sim.params]")
    for k, v in values.items():
        print(f"{k} = {v!r}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
