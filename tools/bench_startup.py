#!/usr/bin/env python3
"""Start-up time of `swarmbus up` for a five-node profile: from the command to every node ready.

Runs the CLI as a user would, several times, and reads the "nodes ready after" figure it prints, plus the
whole command's wall time for a 0.1 s simulated run (start-up, one step, shutdown). Target: ready < 3 s.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

from up_run import VIRTUAL_RIG, run_up

#: The virtual rig with the blob detector, ORRT*, the selector and the SM controller: five nodes.
PROFILE = VIRTUAL_RIG + """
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
    ready, total = [], []
    with tempfile.TemporaryDirectory() as tmp:
        profile = Path(tmp) / "five.toml"
        profile.write_text(PROFILE)
        for i in range(args.runs):
            run = run_up(profile, 0.1, Path(tmp) / f"r{i}.mcap")
            if run.returncode != 0 or run.ready_s is None:
                raise SystemExit(f"run failed ({run.returncode}): {run.output}")
            total.append(run.wall_s)
            ready.append(run.ready_s)
    print(f"five nodes + recorder, {args.runs} runs: ready after median {statistics.median(ready):.2f} s "
          f"(max {max(ready):.2f} s) from the command's start; whole command median {statistics.median(total):.2f} s "
          f"(max {max(total):.2f} s) including CLI import, one sim step and shutdown. Target: < 3 s.")


if __name__ == "__main__":
    main()
