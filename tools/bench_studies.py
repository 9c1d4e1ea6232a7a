"""Benchmarks of issue 7's targets: a 240 s multi-target run, `swarmbus report` of it, a 20-seed compare.

    .venv/bin/python tools/bench_studies.py [--seeds 20] [--jobs 2] [--skip-compare] [--out /tmp/bench7]

Prints wall times next to the targets (< 20 s, < 5 s, < 10 min).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SWARMBUS = [sys.executable, "-c", "from swarmbus.cli import main; main()"]


def timed(cmd: list[str]) -> float:
    t0 = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.monotonic() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench7"))
    ap.add_argument("--pair", nargs=2, default=["circle-sm", "circle-pid"])
    ap.add_argument("--skip-compare", action="store_true")
    args = ap.parse_args()
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    run = args.out / "fig8-sm.mcap"
    from swarmbus.runtime.bus import free_port

    t_run = timed([*SWARMBUS, "up", str(ROOT / "profiles/ab/fig8-sm.toml"), "--duration", "240", "--record", str(run),
                   "--port", str(free_port())])
    print(f"240 s multi-target run (fig8-sm, ends when all targets are tracked): {t_run:.1f} s wall (target < 20 s)")
    t_rep = timed([*SWARMBUS, "report", str(run), "--out", str(args.out / "report")])
    print(f"swarmbus report of it: {t_rep:.1f} s wall (target < 5 s)")
    if not args.skip_compare:
        a, b = (str(ROOT / f"profiles/ab/{p}.toml") for p in args.pair)
        t_cmp = timed([*SWARMBUS, "compare", a, b, "--seeds", str(args.seeds), "--jobs", str(args.jobs),
                       "--out", str(args.out / "compare")])
        print(f"swarmbus compare {' '.join(args.pair)} over {args.seeds} seeds, --jobs {args.jobs}: "
              f"{t_cmp:.1f} s wall (target < 600 s)")


if __name__ == "__main__":
    main()
