"""The one way tests call the swarmbus CLI: the console script of the test's own virtual environment, as a
real subprocess, so that a test sees exactly what a user at a shell sees (stdout, stderr, the exit code).

``swarmbus(...)`` runs a command to its end; ``start_swarmbus(...)`` starts a long-running one (``up``,
``router``) and returns the process, which ``stop_all`` (called by an autouse fixture in conftest.py) ends
if a test failed half-way.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

#: The ``swarmbus`` script beside this interpreter (the venv the tests run in).
SWARMBUS = str(Path(sys.executable).with_name("swarmbus"))

_started: list[subprocess.Popen[str]] = []


def cli_env(extra_path: Path | None = None, env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a CLI call: wide tables (COLUMNS=200), ``extra_path`` in front of PYTHONPATH."""
    out = {**os.environ, "COLUMNS": "200", **(env or {})}
    if extra_path is not None:
        out["PYTHONPATH"] = os.pathsep.join(p for p in (str(extra_path), out.get("PYTHONPATH", "")) if p)
    return out


def swarmbus(*args: str, cwd: Path | None = None, timeout: float = 120.0, check: bool = False,
             extra_path: Path | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``swarmbus ARGS`` to its end and capture its output; ``check`` asserts the exit code is 0."""
    proc = subprocess.run([SWARMBUS, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=cli_env(extra_path, env))
    if check and proc.returncode != 0:
        raise AssertionError(f"swarmbus {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    return proc


def start_swarmbus(*args: str, cwd: Path | None = None, extra_path: Path | None = None,
                   env: dict[str, str] | None = None, **popen: Any) -> subprocess.Popen[str]:
    """Start ``swarmbus ARGS`` in the background (stdout and stderr piped unless given) and return it."""
    popen.setdefault("stdout", subprocess.PIPE)
    popen.setdefault("stderr", subprocess.PIPE)
    proc = subprocess.Popen([SWARMBUS, *args], cwd=cwd, text=True, env=cli_env(extra_path, env), **popen)
    _started.append(proc)
    return proc


def stop_all() -> None:
    """End every process ``start_swarmbus`` started that still runs: SIGINT (a host stops its nodes), then kill."""
    while _started:
        proc = _started.pop()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def children_of(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (a host's nodes), from /proc."""
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return found


def alive(pids: set[int]) -> set[int]:
    """Those of ``pids`` that still run (zombies, which have exited, do not count)."""
    out = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.add(pid)
    return out
