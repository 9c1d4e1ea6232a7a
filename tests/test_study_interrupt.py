"""A study stopped from outside (SIGTERM from a scheduler, `kill`, a CI timeout) ends its runs with it: no task
host process or node keeps running after `swarmbus compare` has gone."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from support.cli import alive, start_swarmbus

PROFILES = Path(__file__).resolve().parents[1] / "profiles" / "ab"


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid``."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


@pytest.mark.slow
def test_a_terminated_compare_leaves_no_run_behind(tmp_path: Path) -> None:
    proc = start_swarmbus("compare", str(PROFILES / "circle-sm.toml"), str(PROFILES / "circle-pid.toml"),
                          "--seeds", "1", "--duration", "3000", "--jobs", "1", "--out", str(tmp_path / "study"))
    deadline = time.monotonic() + 60.0
    hosts: set[int] = set()
    nodes: set[int] = set()
    while time.monotonic() < deadline and not nodes:  # a task host with its nodes started
        hosts = _children(proc.pid)
        nodes = set().union(*(_children(h) for h in hosts)) if hosts else set()
        time.sleep(0.2)
    assert nodes, "no run started"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 10.0  # the run itself would take minutes
    while alive(hosts | nodes) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not alive(hosts | nodes)
