#!/usr/bin/env python3
"""Wall time of a simulated run with rendering and recording, as `swarmbus up` runs it.

By default the virtual rig alone: the simulator renders 10 fps frames of the default micromaze with three
bouncing targets and the recorder writes everything (issue 3's target: a 240 s run in < 10 s of wall time).
``--closed-loop`` adds the truth detector, a fixed path and the SM controller, so every step also carries
detection and control through the sim clock's rounds. Pass a profile (e.g. profiles/ab/fig8-sm.toml) to
time any other run; ``--full`` keeps its simulator going after every target is tracked, so the run lasts
the whole ``--duration`` (issue 7's target: a 240 s Fig. 8 run in < 20 s of wall time):

    .venv/bin/python tools/bench_sim_run.py profiles/ab/fig8-sm.toml --full --runs 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from up_run import VIRTUAL_RIG, run_up

CLOSED_LOOP = """
[nodes.detector]
plugin = "truth"
[nodes.path]
plugin = "fixed_path"
[nodes.path.params]
shape = "points"
points_um = [[300.0, 300.0], [300.0, 300.0]]
[nodes.controller]
plugin = "sm"
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("profile", nargs="?", help="profile to run (default: the virtual rig alone)")
    parser.add_argument("--duration", type=float, default=240.0, help="simulated seconds")
    parser.add_argument("--closed-loop", action="store_true", help="add detection, a path and the SM controller")
    parser.add_argument("--full", action="store_true",
                        help="with a profile: its node 'sim' does not stop the run when every target is tracked")
    parser.add_argument("--runs", type=int, default=1, help="repeat the run and report each and the median")
    args = parser.parse_args()
    walls = [run_once(args) for _ in range(args.runs)]
    if args.runs > 1:
        print(f"median of {args.runs} runs: {statistics.median(walls):.1f} s wall")


def run_once(args: argparse.Namespace) -> float:
    """One run as the options say; prints its line and returns its wall time (s)."""
    with tempfile.TemporaryDirectory() as tmp:
        profile = Path(args.profile) if args.profile else Path(tmp) / "rig.toml"
        if not args.profile:
            profile.write_text(VIRTUAL_RIG + (CLOSED_LOOP if args.closed_loop else ""))
        elif args.full:
            profile = Path(tmp) / profile.name
            profile.write_text(f'extends = "{Path(args.profile).resolve()}"\n[nodes.sim.params]\nstop_when_done = false\n')
        record = Path(tmp) / "run.mcap"
        run = run_up(profile, args.duration, record)
        if run.returncode != 0:
            sys.exit(f"run failed ({run.returncode}): {run.output}")
        size = record.stat().st_size / 1e6
    sim = "?" if run.simulated_s is None else f"{run.simulated_s:g}"
    ready = "?" if run.ready_s is None else f"{run.ready_s:.2f}"
    print(f"{profile.name}: {sim} s simulated in {run.wall_s:.1f} s wall (nodes ready after {ready} s), "
          f"recording {size:.0f} MB", flush=True)
    return run.wall_s


if __name__ == "__main__":
    main()
