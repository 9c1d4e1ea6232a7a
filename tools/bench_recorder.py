#!/usr/bin/env python3
"""Recorder throughput with zero loss: a sender floods the bus, the real recorder node writes MCAP.

The recorder runs as the runtime runs it (``python -m swarmbus.runtime.node``, raw mode, plugin ``mcap``); the sender
publishes Swarm messages (about 200 bytes of JSON) as fast as the bus accepts them. The figure is messages
in the file divided by the span of their receipt times, and the file must hold every message sent.
Target: >= 20,000 messages/s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from swarmbus.config.zenoh import hub_settings, node_settings
from swarmbus.contract.messages import Swarm, encode
from swarmbus.record.mcap_file import read_recording
from swarmbus.runtime.bus import Bus, free_port, open_session, sys_key

RIG = "bench"


def sender(port: int, count: int) -> None:
    with open_session(node_settings(f"tcp/127.0.0.1:{port}")) as session:
        bus = Bus(session, RIG)
        time.sleep(1.0)
        for i in range(count):
            msg = Swarm(stamp_ns=i * 1_000_000, source="flood", seq=i + 1, x_um=i * 0.5, y_um=1000.0 - i * 0.25,
                        heading_rad=0.1, length_um=200.0, confidence=0.9)
            bus.put(f"swarmbus/{RIG}/swarm", encode(msg))
        # Closing a session drops what its transmission queue still holds, so stay until it has drained
        # (the runtime's nodes only close after the end of the run, long after their last message).
        time.sleep(5.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--role", default="main")
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--count", type=int, default=100_000)
    args = parser.parse_args()
    if args.role == "sender":
        return sender(args.port, args.count)
    port = free_port()
    with tempfile.TemporaryDirectory() as tmp, open_session(hub_settings({}, port=port)) as session:
        bus = Bus(session, RIG)
        path = Path(tmp) / "flood.mcap"
        ready = []
        bus.subscribe(sys_key(RIG, "ready"), lambda s: ready.append(1))
        spec = {"name": "recorder", "plugin": "mcap", "params": {"path": str(path)}, "rate_hz": 0.0, "rig": RIG,
                "seed": 0, "clock": {"mode": "wall"}, "hub": f"tcp/127.0.0.1:{port}", "raw": True}
        rec = subprocess.Popen([sys.executable, "-m", "swarmbus.runtime.node"], stdin=subprocess.PIPE)
        assert rec.stdin is not None
        rec.stdin.write(json.dumps(spec).encode())
        rec.stdin.close()
        while not ready:
            time.sleep(0.01)
        bus.put(sys_key(RIG, "go"), json.dumps({"nodes": ["recorder"]}).encode())
        t0 = time.monotonic()
        subprocess.run([sys.executable, __file__, "--role", "sender", "--port", str(port), "--count", str(args.count)],
                       check=True)
        bus.put(sys_key(RIG, "end"), json.dumps({"expect": {"swarm": args.count}}).encode())
        rec.wait(timeout=60)
        wall = time.monotonic() - t0
        recording = read_recording(path, decode=False)
        times = [m.log_time_ns for m in recording.messages]
        span = (max(times) - min(times)) / 1e9
        size = path.stat().st_size / 1e6
    got = len(recording.messages)
    loss = args.count - got
    print(f"recorded {got} of {args.count} messages (loss {loss}), {got / span:,.0f} msg/s over {span:.2f} s of "
          f"receipt times; {size:.1f} MB file; {wall:.1f} s wall in all (target >= 20,000 msg/s, zero loss)")


if __name__ == "__main__":
    main()
