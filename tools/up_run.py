"""`swarmbus up` run as a user runs it, for the benchmark scripts: the virtual rig's profile and one timed run.

Shared by bench_sim_run.py and bench_startup.py (the scripts import it from this folder), so both time the
same command and read the same figures from its output.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

#: The virtual rig alone: the simulator in the default micromaze with three bouncing targets, sim clock.
VIRTUAL_RIG = """
rig = "bench"
seed = 3
[clock]
mode = "sim"
[world]
name = "maze-default"
[nodes.sim]
plugin = "simulator"
[nodes.sim.params]
n_targets = 3
stop_when_done = false
"""


@dataclass(frozen=True)
class UpRun:
    """One `swarmbus up`: its wall time, the figures it printed (None where absent) and its output."""

    wall_s: float
    ready_s: float | None
    simulated_s: float | None
    returncode: int
    output: str


def run_up(profile: Path, duration_s: float, record: Path) -> UpRun:
    """Run `swarmbus up PROFILE --duration S --record FILE` with this interpreter's swarmbus and time it."""
    swarmbus = str(Path(sys.executable).with_name("swarmbus"))
    t0 = time.monotonic()
    out = subprocess.run([swarmbus, "up", str(profile), "--duration", str(duration_s), "--record", str(record)],
                         capture_output=True, text=True)
    wall = time.monotonic() - t0
    text = " ".join(out.stderr.split())
    ready = re.search(r"nodes ready after ([0-9.]+) s", text)
    sim = re.search(r"([0-9.]+) s simulated", text)
    return UpRun(wall, float(ready.group(1)) if ready else None, float(sim.group(1)) if sim else None,
                 out.returncode, text)
