"""Shared fixtures: free loopback ports, and a third-party plugin distribution built from
tests/fixtures/thirdparty and installed for the test session. Tests call the CLI through tests/support/cli.py.

Tests marked ``slow`` start hosts, routers or other long-running processes (real runs); ``pytest -m "not slow"``
runs the rest in a fraction of the time. A test module whose every test is a real run marks itself with
``pytestmark = pytest.mark.slow``.

Test distributions are installed into a folder of their own that the session puts on PYTHONPATH, so the
CLI and every node process it starts find them through the entry points, while the virtual environment
itself (and any other test session running beside this one) never sees them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from support.cli import SWARMBUS, stop_all, swarmbus

from swarmbus.runtime.bus import free_port

FIXTURES = Path(__file__).parent / "fixtures"

#: The old name of :func:`support.cli.swarmbus`, for tests written before it; new tests import that.
run_cli = swarmbus
__all__ = ["SWARMBUS", "pip_install", "run_cli"]


def pip_install(src: Path, tmp: Path) -> Path:
    """Build a distribution from a copy of ``src`` and install it into ``tmp/site``, which is returned."""
    work = tmp / src.name
    shutil.copytree(src, work)
    site = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(site), str(work)], check=True, capture_output=True, timeout=300)
    return site


@pytest.fixture(scope="session")
def walker_dist(tmp_path_factory: pytest.TempPathFactory):
    """The throwaway third-party distribution 'swarmbus-walker' (plugins walker and homing), installed."""
    site = pip_install(FIXTURES / "thirdparty", tmp_path_factory.mktemp("walker"))
    before = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(site), before or "") if p)
    yield "swarmbus-walker"
    if before is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = before


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture(autouse=True)
def _no_cli_process_outlives_its_test():
    """A test that fails half-way still stops what it started with ``support.cli.start_swarmbus``."""
    yield
    stop_all()
