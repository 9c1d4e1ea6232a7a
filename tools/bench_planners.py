#!/usr/bin/env python
"""Planner benchmark: mazes x seeds x planners against the exact optimum (same as `swarmbus bench planners`).

    .venv/bin/python tools/bench_planners.py --seeds 3 --queries 3 --out bench-planners
"""

from __future__ import annotations

import typer

from swarmbus.cli.bench import planners

if __name__ == "__main__":
    typer.run(planners)
