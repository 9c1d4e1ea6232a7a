"""Benchmark of the blob detector: time per frame on one core, and accuracy against truth.

Renders simulator frames of the default maze (default noise, blur and illumination), encodes them as the
simulator does (JPEG, quality 90 unless ``--quality``), then times the detector node's whole path per frame: base64 and JPEG
decoding, analysis, tracking and publishing. Two scenes:

- ``--scene random`` (the default): the swarm at a random pose in every frame and three still targets, so
  every frame is searched whole;
- ``--scene run``: a simulated run, the swarm wandering under a slowly turning field and three targets
  bouncing at 16 um/s, frames as a 10 fps camera sees them (the detector searches windows around the last
  detections between whole-frame searches).

Issue 7's target is <= 2 ms per default 600x600 frame in the run scene:

    .venv/bin/python tools/bench_detector.py --scene run --size 600 --walls world
    .venv/bin/python tools/bench_detector.py [--frames 300] [--size 1024]

Wall time and CPU time are both printed (the CPU time is the fairer figure on a loaded machine).
"""

from __future__ import annotations

import argparse
import math
import os
import time

import cv2
import numpy as np
from swarmbus_plugins.detectors.blob import BlobDetector
from swarmbus_plugins.simulator.node import target_message
from swarmbus_plugins.simulator.physics import Drive, Setup, Simulation
from swarmbus_plugins.simulator.render import Camera, RenderOptions, encode_frame
from swarmbus_plugins.worlds import world_files

from swarmbus.config.world import load_world_toml
from swarmbus.contract.messages import Frame, Swarm, Target
from swarmbus.contract.testing import make_plugin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--size", type=int, default=1024, help="frame width and height in pixels")
    ap.add_argument("--world", default="maze-default")
    ap.add_argument("--scene", choices=("random", "run"), default="random")
    ap.add_argument("--quality", type=int, default=90, help="JPEG quality of the frames (the simulator's jpeg_quality)")
    ap.add_argument("--walls", choices=("none", "world"), default="none", help="the detector's walls parameter")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    world = load_world_toml(world_files()[args.world])
    cam = Camera(world, RenderOptions(um_per_px=world.width_um / args.size), seed=0)
    raster = world.raster(5.0)
    rng = np.random.default_rng(0)

    def free(clear: float) -> np.ndarray:
        while True:
            p = rng.uniform(0, world.width_um, 2)
            if raster.clearance_at(p) > clear:
                return p

    truths, frames, target_sets = [], [], []
    if args.scene == "random":
        targets = [Target(id=i, x_um=float(p[0]), y_um=float(p[1]), radius_um=104.0, active=i != 2)
                   for i, p in enumerate(free(140) for _ in range(3))]
        for k in range(args.frames):
            while True:
                p = free(110)
                if all(math.hypot(p[0] - t.x_um, p[1] - t.y_um) > 260 for t in targets):
                    break
            s = Swarm(stamp_ns=k * 100_000_000, x_um=float(p[0]), y_um=float(p[1]),
                      heading_rad=float(rng.uniform(-math.pi, math.pi)), length_um=float(rng.uniform(180, 230)))
            truths.append(s)
            target_sets.append(targets)
            frames.append(Frame.from_bytes(s.stamp_ns, encode_frame(cam.render(s, targets), quality=args.quality), "jpeg"))
    else:
        sim = Simulation(world, setup=Setup(n_targets=3), seed=0)
        for k in range(args.frames):
            sim.set_drive(Drive(math.sin(k / 30.0) * math.pi, 1.0, True))  # wander, now and then along walls
            sim.advance(k * 100_000_000)
            sw = sim.swarm
            s = Swarm(stamp_ns=k * 100_000_000, x_um=sw.x_um, y_um=sw.y_um, heading_rad=sw.heading_rad,
                      length_um=sim.model.length_um)
            targets = [target_message(t) for t in sim.targets]
            truths.append(s)
            target_sets.append(targets)
            frames.append(Frame.from_bytes(s.stamp_ns, encode_frame(cam.render(s, targets), quality=args.quality), "jpeg"))
    plugin, node = make_plugin(BlobDetector, {"walls": args.walls}, world=world)
    plugin.on_message("frame", frames[0])  # configure once outside the timing
    node.published.clear()
    t0, c0 = time.perf_counter(), time.process_time()
    for f in frames:
        plugin.on_message("frame", f)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    swarms = [m for t, m in node.published if t == "swarm"]
    tsets = [m for t, m in node.published if t == "targets"]
    centre = [math.hypot(d.x_um - s.x_um, d.y_um - s.y_um) for d, s in zip(swarms, truths, strict=True)]
    length = [abs(d.length_um / s.length_um - 1) for d, s in zip(swarms, truths, strict=True)]
    heading = [abs(math.remainder(d.heading_rad - s.heading_rad, math.pi)) for d, s in zip(swarms, truths, strict=True)]
    radius = [min(abs(t.radius_um - g.radius_um) for g in gs) for ts, gs in zip(tsets, target_sets, strict=True)
              for t in ts.targets]
    false = sum(1 for ts, gs in zip(tsets, target_sets, strict=True) for t in ts.targets
                if min(math.hypot(t.x_um - g.x_um, t.y_um - g.y_um) for g in gs) > 20)
    print(f"frames: {len(frames)} at {cam.shape[1]}x{cam.shape[0]} px ({cam.options.um_per_px:.3f} um/px), "
          f"scene {args.scene}, walls {args.walls}, one core")
    print(f"detector: {len(frames) / elapsed:.1f} frames/s ({1000 * elapsed / len(frames):.2f} ms/frame wall, "
          f"{1000 * cpu / len(frames):.2f} ms/frame CPU)")
    print(f"swarm lost: {sum(d.lost for d in swarms)}; centre error median {np.median(centre):.2f} um, "
          f"p95 {np.percentile(centre, 95):.2f} um; length error median {100 * np.median(length):.2f} %; "
          f"heading error median {math.degrees(float(np.median(heading))):.2f} deg (mod pi)")
    print(f"targets: {sum(len(ts.targets) for ts in tsets)} reported of {sum(len(gs) for gs in target_sets)}, "
          f"{false} false, radius error median {np.median(radius):.2f} um, "
          f"ids seen {sorted({t.id for ts in tsets for t in ts.targets})}")


if __name__ == "__main__":
    main()
