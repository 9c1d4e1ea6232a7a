"""Benchmark of the `pylon` camera plugin through Basler's SDK and its camera emulator, with detection.

The emulator serves simulator frames of 1024 x 1040 Mono8 (the paper's camera: a 2048 x 2080 um arena at
2 um per pixel) from files; the plugin grabs as fast as the SDK delivers (the emulator asked for 200 fps) and
publishes JPEG frames, and the blob detector analyses each one. Two figures:

- grab + encode rate of the camera plugin alone (frames per second of wall time, and CPU ms per frame);
- the same with the detector on each frame (decode, whole-frame search, tracking), and its centre error.

The swarm poses are drawn fresh from a generator with fixed seeds (``--seed``), each frame a different pose;
the error is the distance from the detected centre to the nearest drawn pose (poses are at least 300 um
apart, so the match is unambiguous).

    PYLON_CAMEMU=1 .venv/bin/python tools/bench_camera.py [--frames 300] [--poses 12] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("PYLON_CAMEMU", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from swarmbus_plugins.cameras.pylon import PylonCamera  # noqa: E402
from swarmbus_plugins.detectors.blob import BlobDetector  # noqa: E402
from swarmbus_plugins.simulator.render import Camera, RenderOptions  # noqa: E402

from swarmbus.config.world import world_from_dict  # noqa: E402
from swarmbus.contract.messages import Swarm  # noqa: E402
from swarmbus.contract.testing import make_plugin  # noqa: E402

WORLD = world_from_dict({"size_um": [2048.0, 2080.0], "walls": []}, "bench-camera")


def draw_poses(n: int, seed: int) -> list[Swarm]:
    """``n`` swarm poses at least 300 um apart and 250 um from the border, from a seeded generator."""
    rng = np.random.default_rng(seed)
    poses: list[Swarm] = []
    while len(poses) < n:
        x, y = rng.uniform(250, 1800), rng.uniform(250, 1830)
        if all(np.hypot(x - p.x_um, y - p.y_um) >= 300 for p in poses):
            poses.append(Swarm(stamp_ns=0, x_um=float(x), y_um=float(y), heading_rad=float(rng.uniform(-3, 3)),
                               length_um=float(rng.uniform(150, 250))))
    return poses


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--poses", type=int, default=12)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    poses = draw_poses(args.poses, args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        renderer = Camera(WORLD, RenderOptions(um_per_px=2.0), seed=args.seed)
        for i, pose in enumerate(poses):
            cv2.imwrite(str(Path(tmp) / f"frame{i:03d}.png"), renderer.render(pose, []))
        features = {"TestImageSelector": "Off", "ImageFileMode": "On", "ImageFilename": tmp}
        cam, node = make_plugin(PylonCamera, {"features": features, "fps": 200.0, "exposure_us": 1000.0, "timestamp_hz": 0.0})
        try:
            for label, detect in (("camera alone", False), ("camera + blob detector", True)):
                det, dnode = make_plugin(BlobDetector, {"um_per_px": 2.0, "search_every": 1}, world=WORLD)
                node.published.clear()
                wall0, cpu0 = time.perf_counter(), time.process_time()
                for _ in range(args.frames):
                    cam.on_tick(0)
                    if detect and node.published:
                        det.on_message("frame", node.published[-1][1])
                wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
                n = sum(1 for t, _ in node.published if t == "frame")
                line = (f"{label}: {n} frames of 1024x1040 Mono8 in {wall:.2f} s: {n / wall:.0f} frames/s, "
                        f"{1000 * cpu / max(n, 1):.2f} ms CPU per frame")
                if detect:
                    found = [m for t, m in dnode.published if t == "swarm" and not m.lost]
                    err = [min(np.hypot(s.x_um - p.x_um, s.y_um - p.y_um) for p in poses) for s in found]
                    line += (f"; swarm found in {len(found)}/{n}, centre error median {np.median(err):.2f} um, "
                             f"max {np.max(err):.2f} um")
                print(line)
        finally:
            cam.close()


if __name__ == "__main__":
    main()
