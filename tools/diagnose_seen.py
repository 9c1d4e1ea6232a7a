"""Where the fit's model misses a recording: its errors along and across the predicted axis against the known share.

    .venv/bin/python tools/diagnose_seen.py RUN.mcap --base profiles/ab/paper-fig8-sm.toml [--at TWIN.toml]
    .venv/bin/python tools/diagnose_seen.py --variant 642 [--set heading_noise_rad_sqrt_s=0]

The fit's model (with the base's known structure, seen as a camera sees the ribbon unless the base detects
with the ``truth`` detector) predicts the recording's 2-s windows at the plant parameters of ``--at`` (a
profile with a simulator node: a twin, or the plant of a simulated run; by default the base itself, the
truth for a run of the base's plant). ``--variant N`` instead records the rendered identification run of the
paper rig's variant N in one process (tools/bench_fit.py --seen's plant; ``--set`` changes plant fields, in
the plant and the structure alike) and takes its plant as the truth, each window at the plant's own speed
(its whole mobility factor over the window, where a fit reads the mobility's path).

Per step it prints the mean squared error along the predicted axis and across it, beside the known share
drawn as the fit draws it (the heading noise with a seen ribbon's bend of its corrections, the slip, the end
exchange along the bent arc, the diffusion of ``--at``), each part apart, over the windows whose predicted axis
does not flip and over those where it does. The detection jitter is not in the share: it adds about 2 j^2 per
axis at every step. Where the measured error grows beyond the known share, the fit reads the rest as diffusion
(and, along the axis, as mobility): the excess names the direction of what the model lacks, and its growth
with the step, which column takes it. A development tool, not a test: a few seconds per recording, about 30 s
with ``--variant`` (docs/twin.md, section 5, twenty-ninth session).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from swarmbus_plugins.simulator.fitter import base_simulator, fit_options, recorded_inputs
from swarmbus_plugins.simulator.identify import (
    _capped,
    _drives,
    _known_noise,
    _Noise,
    _period,
    _predicted,
    _predicted_turns,
    _Prediction,
    _window_noise,
    _Windows,
    _windows,
    grid_substep,
    model_theta,
)
from swarmbus_plugins.simulator.node import swarm_model

from swarmbus.cli.fit import recorded_arrays
from swarmbus.config.profile import load_raw

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from bench_fit import seen_profile  # noqa: E402
from support.rendered import identify_rendered  # noqa: E402

COPIES = 8
PARTS = ("heading", "slip", "end", "diffusion")


def window_mobility(t_s: np.ndarray, factor: np.ndarray, t0: np.ndarray, horizon_s: float) -> np.ndarray:
    """(W,) the plant's whole mobility factor (one per detection at ``t_s``) averaged over each window."""
    first, last = np.searchsorted(t_s, t0), np.searchsorted(t_s, t0 + horizon_s)
    total = np.concatenate([[0.0], np.cumsum(factor)])
    return (total[last] - total[first]) / np.maximum(last - first, 1)


def along_across(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(W, H, 2) the components of ``v`` (W, H, 2) along and across ``axis`` (W, H)."""
    c, s = np.cos(axis), np.sin(axis)
    return np.stack([v[..., 0] * c + v[..., 1] * s, -v[..., 0] * s + v[..., 1] * c], axis=-1)


def known_parts(predicted: _Prediction, win: _Windows, full: _Noise, max_turn_rate: float,
                period: float) -> dict[str, np.ndarray]:
    """Each part of the known noise ``full`` alone, its share (W, H, 2: along and across the predicted axis)
    drawn as the fit draws it."""
    axis, pred = predicted.axis, predicted.traj - predicted.still
    alone = {"heading": replace(full, diffusion=0.0, slip_um_s=0.0, end_um=0.0),
             "slip": replace(full, diffusion=0.0, heading=0.0, end_um=0.0),
             "end": replace(full, diffusion=0.0, heading=0.0, slip_um_s=0.0),
             "diffusion": replace(full, heading=0.0, slip_um_s=0.0, end_um=0.0)}
    capped = _capped(axis, win, max_turn_rate, period)
    rng = np.random.default_rng(1)
    parts = {}
    for name, noise in alone.items():
        acc = np.zeros((*axis.shape, 2))
        for i in range(COPIES):
            # the model's own heading draws (where the fit makes them) belong to the heading's part alone
            share = predicted.heading_draw(i) if name == "heading" else None
            draw = _window_noise(rng, win, pred, axis, period, noise, capped, share, predicted.curvature)
            acc += along_across(draw, axis) ** 2 / COPIES
        parts[name] = acc
    return parts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, nargs="?", help="a recording with command and swarm topics")
    ap.add_argument("--base", type=Path, help="the base profile the fit takes the structure from")
    ap.add_argument("--at", type=Path, help="a profile whose simulator sets the plant parameters (default: --base)")
    ap.add_argument("--variant", type=int, help="record the rendered paper-rig variant N in process instead")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="with --variant: a plant field set in the plant and the structure alike (repeatable)")
    ap.add_argument("--horizon", type=float, default=2.0, help="window length (s)")
    args = ap.parse_args(argv)
    if (args.run is None) == (args.variant is None) or (args.run is not None and args.base is None):
        ap.error("give RUN.mcap with --base, or --variant N")
    with tempfile.TemporaryDirectory() as folder:
        if args.variant is not None:
            sets = {k: float(v) for k, v in (item.split("=") for item in args.set)}
            base = seen_profile(Path(folder), args.variant, sets)
            _, rec, _ = identify_rendered(base, args.variant)
            cmd, det, mobility = rec.commands, rec.detections, rec.mobility
            label = f"variant {args.variant}" + "".join(f", {item}" for item in args.set)
        else:
            base, label, mobility = args.base, str(args.run), None
            cmd, det = recorded_inputs(*recorded_arrays(args.run))
        nodes = load_raw(base)["nodes"]
        opt = fit_options(base_simulator(nodes)[1], nodes, {"horizon_s": args.horizon})
        at = base_simulator(load_raw(args.at)["nodes"] if args.at else nodes)[1]
    period = _period(det)
    opt = replace(opt, base=swarm_model(at), substep_s=grid_substep(period, opt.substep_s))
    theta = model_theta(opt.base)
    win = _windows(cmd, det, opt, float(det.t_s[0]), float(det.t_s[-1]) - args.horizon, args.horizon, opt.stride_s)
    # a variant's windows go at the plant's own speed, its whole mobility factor over each (the fit reads a path)
    scale = None if mobility is None else window_mobility(det.t_s, mobility, win.t0, args.horizon)
    win = replace(win, doubtful=None, scale=scale)
    # the model acts half a substep early (see identify.fit): its latency is the delay plus half a substep
    drives = _drives(cmd, win, at.command_latency_s + 0.5 * opt.substep_s, opt.substep_s)
    predicted = _predicted(theta, drives, win, opt)
    full = _known_noise(opt, at.tau_heading_s, diffusion=at.noise_um_sqrt_s)
    parts = known_parts(predicted, win, full, float(theta[1]), period)
    measured = along_across(win.obs - predicted.traj, predicted.axis) ** 2
    flipped = _predicted_turns(predicted.axis)[1].any(axis=1)
    print(f"{label}: {len(win.t0)} windows of {args.horizon:g} s ({flipped.sum()} with a predicted flip), "
          f"{'seen' if opt.rendered else 'reference point'}, at {args.at or 'the base'}'s parameters; "
          f"mean squared error (um^2): measured / known = {' + '.join(PARTS)}")
    for title, rows in (("windows without a flip", ~flipped), ("windows with a flip", flipped)):
        print(f"  {title}")
        for k in sorted({0, win.steps // 4, win.steps // 2, 3 * win.steps // 4, win.steps - 1}):
            m = win.mask[:, k] & rows
            if not m.any():
                continue
            cells = []
            for j in (0, 1):
                shares = [float(np.mean(parts[p][m, k, j])) for p in PARTS]
                cells.append(f"{np.mean(measured[m, k, j]):7.1f} / {sum(shares):6.1f} = "
                             + " + ".join(f"{s:5.1f}" for s in shares))
            print(f"    {(k + 1) * win.every * opt.substep_s:4.1f} s  along {cells[0]}   across {cells[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
