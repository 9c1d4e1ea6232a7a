"""Benchmark of the virtual rig: physics substeps per second, rendered frames per second, frame encoding.

    .venv/bin/python tools/bench_sim.py [--world maze-default] [--seconds 3]

Targets (issue 3): >= 5,000 physics steps/s on one core without rendering; >= 200 rendered 1024 x 1024
frames/s (encoding measured separately). Also prints the frame cost of a 240 s run at 10 fps with the
default camera (whole arena at 5 um/px, JPEG quality 90), and (issue 7, target <= 1.5 ms) the simulator
node's whole frame path per frame in CPU time: render, JPEG 90, base64 into a ``Frame`` and its JSON
encoding for the bus (the bus's own put is measured by tools/bench_bus.py).
"""

from __future__ import annotations

import argparse
import math
import time

from swarmbus_plugins.simulator.physics import Drive, Setup, Simulation
from swarmbus_plugins.simulator.render import Camera, RenderOptions, encode_frame

from swarmbus.config.registry import registry
from swarmbus.contract.messages import Frame, Swarm, Target, encode


def rate(fn, seconds: float) -> tuple[float, int]:
    """Calls of ``fn`` per second over about ``seconds``."""
    n, t0 = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        for _ in range(50):
            fn()
        n += 50
    return n / elapsed, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default="maze-default")
    ap.add_argument("--seconds", type=float, default=3.0, help="time per measurement")
    args = ap.parse_args()
    world = registry().worlds[args.world]()

    sim = Simulation(world, setup=Setup(n_targets=3), seed=0)
    k = [0]

    def step() -> None:
        k[0] += 1
        sim.set_drive(Drive(math.sin(k[0] / 300.0) * math.pi, 1.0, True))  # wander, hitting walls
        sim.step()

    steps, n = rate(step, args.seconds)
    print(f"physics: {steps:,.0f} substeps/s ({n} substeps, swarm + 3 targets, {world.name}); "
          f"{steps * sim.setup.substep_s:,.0f}x real time at {sim.setup.substep_s * 1000:g} ms substeps; "
          f"collisions {sim.swarm.collisions}")

    swarm = Swarm(stamp_ns=0, x_um=300.0, y_um=300.0, heading_rad=0.3, length_um=200.0)
    targets = [Target(id=i, x_um=700.0 + 600 * i, y_um=1500.0, radius_um=104.0, active=i != 1) for i in range(3)]
    for label, opts in (("1024x1024", RenderOptions(um_per_px=world.width_um / 1024)),
                        ("default 600x600 (5 um/px)", RenderOptions())):
        cam = Camera(world, opts, seed=0)
        img = cam.render(swarm, targets)

        def render(cam: Camera = cam) -> None:
            swarm.x_um = 300.0 + (swarm.x_um + 1.0) % 100.0
            cam.render(swarm, targets)

        fps, _ = rate(render, args.seconds)
        line = f"render {label}: {fps:,.0f} frames/s ({1000 / fps:.2f} ms)"
        for fmt, q in (("jpeg", 90), ("jpeg", 75), ("png", 0)):
            enc, _ = rate(lambda fmt=fmt, q=q, img=img: encode_frame(img, fmt, q), args.seconds / 3)
            size = len(encode_frame(img, fmt, q))
            line += f"; {fmt}{q or ''} {1000 / enc:.2f} ms, {size / 1024:.0f} KiB"
        print(line)
        if label.startswith("default"):
            jpeg, _ = rate(lambda img=img: encode_frame(img, "jpeg", 90), args.seconds / 3)
            per_frame = 1 / fps + 1 / jpeg
            print(f"240 s run at 10 fps with the default camera: 2400 frames, {2400 * per_frame:.1f} s of "
                  f"rendering + JPEG 90 and {24000 / steps:.2f} s of physics")

            def frame_path(cam: Camera = cam) -> None:
                swarm.x_um = 300.0 + (swarm.x_um + 1.0) % 100.0
                encode(Frame.from_bytes(0, encode_frame(cam.render(swarm, targets), "jpeg", 90), "jpeg"))

            frame_path()
            n, c0 = 0, time.process_time()
            while (cpu := time.process_time() - c0) < args.seconds:
                frame_path()
                n += 1
            print(f"frame path (render + JPEG 90 + Frame + JSON), default camera: {1000 * cpu / n:.2f} ms CPU per frame")


if __name__ == "__main__":
    main()
