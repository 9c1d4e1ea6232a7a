"""Where the fit's model misses a recording: its errors along and across the predicted axis against the known share.

    .venv/bin/python tools/diagnose_seen.py RUN.mcap --base profiles/ab/paper-fig8-sm.toml [--at TWIN.toml]

The fit's model (with the base's known structure, seen as a camera sees the ribbon unless the base detects
with the ``truth`` detector) predicts the recording's 2-s windows at the plant parameters of ``--at`` (a
profile with a simulator node: a twin, or the plant of a simulated run; by default the base itself, the
truth for a run of the base's plant). Per step it prints the
mean squared error along the predicted axis and across it, beside the known share (the base's heading noise,
slip, end exchange and bend of the corrections, with the diffusion of ``--at``) drawn as the fit draws it.
Where the measured error grows beyond the known share, the fit reads the rest as diffusion (and, along the
axis, as mobility): the excess names the direction of what the model lacks. A development tool, not a test.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from swarmbus_plugins.simulator.fitter import base_simulator, fit_options, recorded_inputs
from swarmbus_plugins.simulator.identify import (
    _capped,
    _drives,
    _known_noise,
    _period,
    _window_noise,
    _windows,
    model_theta,
    trajectory,
)
from swarmbus_plugins.simulator.node import swarm_model

from swarmbus.cli.fit import recorded_arrays
from swarmbus.config.profile import load_raw

COPIES = 8


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a recording with command and swarm topics")
    ap.add_argument("--base", type=Path, required=True, help="the base profile the fit takes the structure from")
    ap.add_argument("--at", type=Path, help="a profile whose simulator sets the plant parameters (default: --base)")
    ap.add_argument("--horizon", type=float, default=2.0, help="window length (s)")
    args = ap.parse_args(argv)
    nodes = load_raw(args.base)["nodes"]
    opt = fit_options(base_simulator(nodes)[1], nodes, {"horizon_s": args.horizon})
    at = base_simulator(load_raw(args.at)["nodes"] if args.at else nodes)[1]
    theta = model_theta(swarm_model(at))
    cmd, det = recorded_inputs(*recorded_arrays(args.run))
    period = _period(det)
    win = _windows(cmd, det, opt, float(det.t_s[0]), float(det.t_s[-1]) - args.horizon, args.horizon, 0.5)
    # the model acts half a substep early (see identify.fit): its latency is the delay plus half a substep
    drives = _drives(cmd, win, at.command_latency_s + 0.5 * opt.substep_s, opt.substep_s)
    traj = trajectory(theta, drives, win, opt)
    still = trajectory(np.r_[theta[:2], 1e-9, theta[3:]], drives, win, opt)
    pred, axis = traj[..., :2], traj[..., 2]

    def split(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        along = e[..., 0] * np.cos(axis) + e[..., 1] * np.sin(axis)
        return along, -e[..., 0] * np.sin(axis) + e[..., 1] * np.cos(axis)

    along, across = split(win.obs - pred)
    noise = _known_noise(opt, at.tau_heading_s, diffusion=at.noise_um_sqrt_s)
    capped = _capped(axis, win, float(theta[1]), period)
    rng = np.random.default_rng(1)
    known_along, known_across = np.zeros(along.shape), np.zeros(along.shape)
    for _ in range(COPIES):
        a, b = split(_window_noise(rng, win, pred - still[..., :2], axis, period, noise, capped))
        known_along += a ** 2 / COPIES
        known_across += b ** 2 / COPIES
    print(f"{args.run}: {len(win.t0)} windows of {args.horizon:g} s, {'seen' if opt.rendered else 'reference point'}, "
          f"at {args.at or args.base}; mean squared error (um^2) measured / known")
    print(f"  {'step':>6}  {'along the axis':>20}  {'across it':>20}")
    for k in sorted({0, win.steps // 4, win.steps // 2, 3 * win.steps // 4, win.steps - 1}):
        m = win.mask[:, k]
        print(f"  {(k + 1) * period:5.1f}s  {np.mean(along[m, k] ** 2):9.1f} / {np.mean(known_along[m, k]):8.1f}  "
              f"{np.mean(across[m, k] ** 2):9.1f} / {np.mean(known_across[m, k]):8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
