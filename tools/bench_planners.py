#!/usr/bin/env python
"""Planner benchmark, the same as `swarmbus bench planners`: the standard table (mazes x queries x seeds x
planners against the exact optimum) and ORRT* replanning against moving targets (cold and warm plan times).

    .venv/bin/python tools/bench_planners.py --seeds 3 --queries 3 --out bench-planners
    .venv/bin/python tools/bench_planners.py --no-standard --moving-cycles 20 --moving-seeds 3
    .venv/bin/python tools/bench_planners.py --orrt-only --moving-cycles 0
"""

from __future__ import annotations

import typer

from swarmbus.cli.bench import planners

if __name__ == "__main__":
    typer.run(planners)
