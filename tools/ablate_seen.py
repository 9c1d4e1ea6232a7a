"""Which plant effect makes the fit read a rendered rig's diffusion high: replay its commands and ablate.

    .venv/bin/python tools/ablate_seen.py RUN.mcap --plant PLANT.toml [VARIANT ...]

Replays the recording's commands through the plant of PLANT.toml (the profile the recording was made with: a
simulator, whose parameters are the truth, and a blob detector) in one process, draws every frame with the
simulator's camera and detects it with the profile's blob detector. It then reads the fit's growth regression
(the diffusion and the mobility std) at the plant's true parameters twice: from the detections, and from the
reference point itself. Each VARIANT sets plant fields (SwarmModel names, comma-separated ``key=value``;
``as-is`` sets none) in the plant and in the structure the fit takes as known alike, so a variant whose seen
reading falls to the reference point's names an effect the model of the seen centre lacks. With
``--centre-line`` the detector is replaced by the centre line's mean (its offset across the axis times the
camera's gain, FitOptions.seen_bend_gain) at the true heading, which separates the picture from the model.
A development tool, not a test: about 25 s per variant.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.simulator.fitter import base_simulator, fit_options, recorded_inputs
from swarmbus_plugins.simulator.identify import (
    FitOptions,
    _diffusion_and_mobility,
    _drives,
    _growth,
    _period,
    _predicted,
    _windows,
    model_theta,
)
from swarmbus_plugins.simulator.node import command_effect_ns, render_options, simulation_setup, swarm_model
from swarmbus_plugins.simulator.physics import FIELD_OFF, Drive, Simulation, SwarmModel
from swarmbus_plugins.simulator.render import Camera, ribbon_centreline

from swarmbus.cli.fit import recorded_arrays
from swarmbus.config.profile import load_profile, load_raw
from swarmbus.contract.messages import Swarm
from swarmbus.contract.testing import make_plugin
from swarmbus.record.mcap_file import read_recording

Arrays = dict[str, np.ndarray]


def variant(base: SwarmModel, spec: str) -> SwarmModel:
    """``base`` with the fields of ``spec`` (``key=value,...``; ``as-is``: none) set."""
    for item in spec.split(","):
        if item and item != "as-is":
            key, value = item.split("=")
            base = replace(base, **{key: type(getattr(base, key))(float(value))})
    return base


def replay(plant: Path, commands: list, model: SwarmModel, centre_line_gain: float | None,
           seed: int) -> tuple[Arrays, Arrays]:
    """The swarm topic as seen and as the reference point, every 0.1 s, for ``commands`` replayed on ``model``
    with the plant's noise drawn from ``seed``."""
    raw = load_raw(plant)
    sim_params = base_simulator(raw["nodes"])[1]
    world = load_profile(plant).world()
    sim = Simulation(world, model, simulation_setup(sim_params), seed=seed)
    camera = Camera(world, render_options(sim_params), seed=seed + 1000)
    detector_params = next(spec.get("params", {}) for spec in raw["nodes"].values() if spec.get("plugin") == "blob")
    detector, _ = make_plugin(BlobDetector, detector_params, world=world)
    for msg in commands:
        d = msg.data
        drive = Drive(d.get("alpha_d_rad", 0.0), d.get("gamma_v_rad", 0.0), True) if d.get("enabled", True) else FIELD_OFF
        sim.schedule(command_effect_ns(d["stamp_ns"], sim_params.command_latency_s), drive)
    start = commands[0].data["stamp_ns"] - 100_000_000
    sim.time_ns = start
    seen, ref = [], []
    for i in range(1, int((commands[-1].data["stamp_ns"] - start) / 1e8) + 1):
        now = start + i * 100_000_000
        sim.advance(now)
        s = sim.swarm
        pose = Swarm(stamp_ns=now, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad, length_um=sim.length_um)
        ref.append((now / 1e9, s.x_um, s.y_um, s.heading_rad, 0.0))
        if centre_line_gain is None:
            found, _ = detector.detect(camera.render(pose, [], sim.shape), now)
            seen.append((now / 1e9, found.x_um, found.y_um, found.heading_rad, float(found.lost)))
            continue
        ox, oy = ribbon_centreline(pose, sim.shape, 200).mean(axis=0) - (s.x_um, s.y_um)
        c, n = (math.cos(s.heading_rad), math.sin(s.heading_rad)), (-math.sin(s.heading_rad), math.cos(s.heading_rad))
        along, across = ox * c[0] + oy * c[1], centre_line_gain * (ox * n[0] + oy * n[1])
        seen.append((now / 1e9, s.x_um + along * c[0] + across * n[0], s.y_um + along * c[1] + across * n[1],
                     s.heading_rad, 0.0))
    keys = ("t_s", "x_um", "y_um", "heading_rad", "lost")
    return tuple({k: (a[:, i] > 0 if k == "lost" else a[:, i]) for i, k in enumerate(keys)}  # type: ignore[return-value]
                 for a in (np.array(seen), np.array(ref)))


def noise_at_truth(commands: Arrays, swarm: Arrays, opt: FitOptions, latency_s: float) -> tuple[float, float]:
    """The diffusion (um/sqrt(s)) and mobility std the fit's growth regression reads at the plant's parameters."""
    theta = model_theta(opt.base)
    cmd, det = recorded_inputs(commands, swarm)
    t0, t1 = float(det.t_s[0]), float(det.t_s[-1])
    win = _windows(cmd, det, opt, t0, t0 + (1.0 - opt.holdout) * (t1 - t0), opt.horizon_s, opt.stride_s)
    # the model acts half a substep early (see identify.fit)
    drives = _drives(cmd, win, latency_s + 0.5 * opt.substep_s, opt.substep_s)
    predicted = _predicted(theta, drives, win, opt)
    growth = _growth(theta, drives, win, opt, _period(det), predicted)
    diffusion, _, mobility, _ = _diffusion_and_mobility(growth, theta, win, opt, predicted, 0.0)
    return diffusion, mobility


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a recording of the plant with a command topic")
    ap.add_argument("--plant", type=Path, required=True, help="the profile the recording was made with")
    ap.add_argument("--centre-line", action="store_true", help="see the centre line's mean instead of detecting")
    ap.add_argument("--seeds", type=int, default=3, help="replays per variant, their noise drawn afresh (averaged)")
    ap.add_argument("variants", nargs="*", default=["as-is"], help="plant fields to set, key=value,... or as-is")
    args = ap.parse_intermixed_args(argv)
    nodes = load_raw(args.plant)["nodes"]
    sim_params = base_simulator(nodes)[1]
    opt = fit_options(sim_params, nodes, {})
    commands, _ = recorded_arrays(args.run)
    messages = read_recording(args.run, topics={"command"}).topic("command")
    print(f"{args.run}: {len(messages)} commands replayed on {args.plant}; diffusion (um/sqrt(s)) and mobility std "
          f"at the true parameters, seen {'(centre line)' if args.centre_line else '(detected)'} / reference point, "
          f"mean of {args.seeds} replays (one recording's diffusion has a standard error of about 0.5)")
    for spec in args.variants:
        model = variant(swarm_model(sim_params), spec)
        readings = []
        for seed in range(1, args.seeds + 1):
            seen, ref = replay(args.plant, messages, model, opt.seen_bend_gain if args.centre_line else None, seed)
            readings.append(noise_at_truth(commands, seen, replace(opt, base=model), sim_params.command_latency_s)
                            + noise_at_truth(commands, ref, replace(opt, base=model, rendered=False),
                                             sim_params.command_latency_s))
        d_seen, m_seen, d_ref, m_ref = np.mean(readings, axis=0)
        print(f"  {spec:60s} {d_seen:5.2f} {m_seen:6.3f}   {d_ref:5.2f} {m_ref:6.3f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
