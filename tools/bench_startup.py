#!/usr/bin/env python3
"""Start-up time of `swarmbus up` for a five-node profile: from the command to every node ready.

Runs the CLI as a user would, several times, and reads the "nodes ready after" figure it prints, plus the
whole command's wall time for a 0.1 s simulated run (start-up, one step, shutdown). Target: ready < 3 s.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PROFILE = """
rig = "bench"
[clock]
mode = "sim"
[world]
name = "maze-default"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 3
[nodes.detector]
plugin = "blob"
[nodes.planner]
plugin = "orrt_star"
[nodes.selector]
plugin = "shortest_path"
[nodes.controller]
plugin = "sm"
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    swarmbus = str(Path(sys.executable).with_name("swarmbus"))
    ready, total = [], []
    with tempfile.TemporaryDirectory() as tmp:
        profile = Path(tmp) / "five.toml"
        profile.write_text(PROFILE)
        for i in range(args.runs):
            t0 = time.monotonic()
            out = subprocess.run([swarmbus, "up", str(profile), "--duration", "0.1", "--record",
                                  str(Path(tmp) / f"r{i}.mcap")], capture_output=True, text=True, check=True)
            total.append(time.monotonic() - t0)
            found = re.search(r"nodes ready after ([0-9.]+) s", " ".join(out.stderr.split()))
            assert found, out.stderr
            ready.append(float(found.group(1)))
    print(f"five nodes + recorder, {args.runs} runs: ready after median {statistics.median(ready):.2f} s "
          f"(max {max(ready):.2f} s) from the command's start; whole command median {statistics.median(total):.2f} s "
          f"(max {max(total):.2f} s) including CLI import, one sim step and shutdown. Target: < 3 s.")


if __name__ == "__main__":
    main()
