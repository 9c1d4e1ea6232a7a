"""Benchmark: compute time of one controller command (node wrapper included), for ``sm`` and ``pid``.

Feeds each controller node swarm messages moving around a replanned circle (a new path every 5 messages, as
a 2 Hz planner with a 10 fps camera) and reports the time per command. Target: < 1 ms.

    .venv/bin/python tools/bench_controllers.py [--commands 20000] [--points 200]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from swarmbus_plugins.controllers.nodes import PIDController, SMController
from swarmbus_plugins.paths.fixed import circle

from swarmbus.contract.messages import SelectedPath, Swarm
from swarmbus.contract.testing import make_plugin


def bench(cls: type, n_commands: int, n_points: int) -> tuple[float, float]:
    """Mean and 99th-percentile seconds per command."""
    plugin, node = make_plugin(cls)
    rng = np.random.default_rng(0)
    paths = [circle((1500.0, 1500.0), 500.0 + float(rng.normal(0, 2)), n_points) for _ in range(8)]
    times = np.empty(n_commands)
    for i in range(n_commands):
        if i % 5 == 0:
            pts = paths[(i // 5) % len(paths)]
            plugin.on_message("path", SelectedPath(stamp_ns=i * 100_000_000, target_id=0,
                                           points_um=[(float(x), float(y)) for x, y in pts], length_um=0.0))
        a = 2 * math.pi * (i % 1000) / 1000
        msg = Swarm(stamp_ns=i * 100_000_000, x_um=1500.0 + 510.0 * math.cos(a), y_um=1500.0 + 510.0 * math.sin(a),
                    length_um=200.0, confidence=1.0)
        t0 = time.perf_counter()
        plugin.on_message("swarm", msg)
        times[i] = time.perf_counter() - t0
        if len(node.published) > 1000:
            node.published.clear()
    return float(times.mean()), float(np.percentile(times, 99))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commands", type=int, default=20000)
    ap.add_argument("--points", type=int, default=200, help="key points per path")
    args = ap.parse_args()
    for cls in (SMController, PIDController):
        mean, p99 = bench(cls, args.commands, args.points)
        print(f"{cls.name:>4}: {mean * 1e6:7.1f} us/command mean, {p99 * 1e6:7.1f} us p99 "
              f"({args.commands} commands, {args.points}-point paths replanned every 5 commands)")


if __name__ == "__main__":
    main()
