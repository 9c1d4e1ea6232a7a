#!/usr/bin/env python3
"""How soon the coil's field goes off after the last command: the tight figure behind docs/safety.md.

Runs a coil rig (``swarmbus up``, dry-run backend, wall clock) and plays the controller from a Zenoh session
of its own: bursts of commands at 50 Hz, then silence, ``--trials`` times. The delay is from the send of the
last command to the wall stamp of the first ``coil`` message with the field off. The product promises
``watchdog_s`` + one tick + one scheduling slice (0.25 s); tests assert that bound, this reports the figure.
Silence lengths are drawn from a generator with a fixed seed, so the coil's tick phase varies.

    nice -n 10 python tools/bench_watchdog.py --trials 20
"""

from __future__ import annotations

import argparse
import json
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from swarmbus.contract.messages import Command, encode
from swarmbus.runtime.bus import free_port, make_config

PROFILE = """
rig = "wdbench"
seed = 1
[clock]
mode = "wall"
[record]
enabled = false
[nodes.coil]
plugin = "coil"
rate_hz = {rate}
[nodes.coil.params]
watchdog_s = {watchdog}
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--watchdog", type=float, default=0.3)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    d = Path(tempfile.mkdtemp(prefix="wdbench"))
    (d / "rig.toml").write_text(textwrap.dedent(PROFILE.format(rate=args.rate, watchdog=args.watchdog)))
    port = free_port()
    swarmbus = str(Path(sys.executable).with_name("swarmbus"))
    proc = subprocess.Popen([swarmbus, "up", str(d / "rig.toml"), "--port", str(port)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    coil: list[dict[str, Any]] = []
    lock = threading.Lock()
    try:
        conf = make_config({"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
                            "scouting": {"multicast": {"enabled": False}}})
        deadline = time.monotonic() + 60
        while True:
            try:
                session = zenoh.open(conf)
                break
            except zenoh.ZError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        time.sleep(2.0)  # the coil node starts after the hub
        with session:
            def on_coil(sample: Any) -> None:
                with lock:
                    coil.append(json.loads(sample.payload.to_bytes()))

            session.declare_subscriber("swarmbus/wdbench/coil", on_coil)
            delays = []
            for _ in range(args.trials):
                end = time.monotonic() + 0.3 + rng.random() * 0.2
                while time.monotonic() < end:
                    last = time.time_ns()
                    session.put("swarmbus/wdbench/command", encode(Command(stamp_ns=last, alpha_d_rad=0.1,
                                                                           gamma_v_rad=0.1)),
                                attachment=b"bench:1")
                    time.sleep(0.02)
                time.sleep(args.watchdog + 0.4)
                with lock:
                    off = [m["wall_ns"] for m in coil if not m["enabled"] and m["wall_ns"] > last]
                if off:
                    delays.append((min(off) - last) * 1e-9)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    delays.sort()
    bound = args.watchdog + 1 / args.rate + 0.25
    print(f"field off after the last command, {len(delays)} of {args.trials} trials (watchdog {args.watchdog} s, "
          f"{args.rate:g} Hz): median {statistics.median(delays):.3f} s, p95 "
          f"{delays[int(0.95 * (len(delays) - 1))]:.3f} s, max {delays[-1]:.3f} s; promised bound {bound:.3f} s; "
          f"over the bound: {sum(d > bound for d in delays)}")


if __name__ == "__main__":
    main()
