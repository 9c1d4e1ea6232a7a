#!/usr/bin/env python3
"""Bus latency and throughput for 1 KB messages between two node processes on loopback.

The topology is the runtime's: a hub (Zenoh router) in this process, a sender and a receiver as separate
processes that are Zenoh clients of the hub, publishing with the runtime's Bus (reliable, blocking
congestion control, express). Latency is one-way, publisher to subscriber callback, both stamped with the
same machine clock. Targets: p99 < 2 ms at 100 Hz.
"""

from __future__ import annotations

import argparse
import json
import queue
import statistics
import subprocess
import sys
import time

from swarmbus.config.zenoh import hub_settings, node_settings
from swarmbus.runtime.bus import Bus, free_port, open_session

RIG = "bench"


def sender(port: int, count: int, rate_hz: float, size: int) -> None:
    with open_session(node_settings(f"tcp/127.0.0.1:{port}")) as session:
        bus = Bus(session, RIG)
        time.sleep(1.0)  # let the receiver's subscription reach the hub
        pad = b"x" * size
        period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        next_t = time.monotonic()
        for i in range(count):
            if period:
                next_t += period
                while (left := next_t - time.monotonic()) > 0:
                    time.sleep(left)
            bus.put(f"swarmbus/{RIG}/data", time.time_ns().to_bytes(8, "little") + i.to_bytes(4, "little") + pad)
        bus.put(f"swarmbus/{RIG}/end", b"")
        time.sleep(0.5)


def receiver(port: int) -> None:
    q: queue.Queue[tuple[int, int] | None] = queue.Queue()
    with open_session(node_settings(f"tcp/127.0.0.1:{port}")) as session:
        bus = Bus(session, RIG)
        bus.subscribe(f"swarmbus/{RIG}/data",
                      lambda s: q.put((time.time_ns(), int.from_bytes(s.payload.to_bytes()[:8], "little"))))
        bus.subscribe(f"swarmbus/{RIG}/end", lambda s: q.put(None))
        print("ready", flush=True)
        lat, first, last = [], None, None
        while (item := q.get()) is not None:
            recv, sent = item
            first = first or recv
            last = recv
            lat.append((recv - sent) / 1e6)
        print(json.dumps({"latency_ms": lat, "span_s": ((last or 0) - (first or 0)) / 1e9}), flush=True)


def run(port: int, count: int, rate_hz: float, size: int) -> dict:
    recv = subprocess.Popen([sys.executable, __file__, "--role", "receiver", "--port", str(port)],
                            stdout=subprocess.PIPE, text=True)
    assert recv.stdout is not None
    recv.stdout.readline()
    send = subprocess.Popen([sys.executable, __file__, "--role", "sender", "--port", str(port), "--count", str(count),
                             "--rate", str(rate_hz), "--size", str(size)])
    result = json.loads(recv.stdout.readline())
    send.wait()
    recv.wait()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--role", default="main")
    parser.add_argument("--port", type=int, default=0)
    parser.add_argument("--count", type=int, default=1000)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--size", type=int, default=1024 - 12)
    args = parser.parse_args()
    if args.role == "sender":
        return sender(args.port, args.count, args.rate, args.size)
    if args.role == "receiver":
        return receiver(args.port)
    port = free_port()
    with open_session(hub_settings({}, port=port)):
        paced = run(port, args.count, args.rate, args.size)
        lat = sorted(paced["latency_ms"])
        flood_n = 20000
        flood = run(port, flood_n, 0.0, args.size)
    p = lambda q: lat[min(len(lat) - 1, int(q * len(lat)))]  # noqa: E731
    print(f"1 KB at {args.rate:g} Hz, {len(lat)} of {args.count} received: latency p50 {p(0.5):.3f} ms, "
          f"p99 {p(0.99):.3f} ms, max {lat[-1]:.3f} ms, mean {statistics.fmean(lat):.3f} ms (target p99 < 2 ms)")
    got = len(flood["latency_ms"])
    print(f"1 KB flood: {got} of {flood_n} received in {flood['span_s']:.2f} s = "
          f"{got / max(flood['span_s'], 1e-9):,.0f} msg/s ({got * 1024 / max(flood['span_s'], 1e-9) / 1e6:.1f} MB/s)")


if __name__ == "__main__":
    main()
