"""Shared fixtures: the swarmbus CLI as a subprocess, free loopback ports, and a third-party plugin
distribution built from tests/fixtures/thirdparty and installed into the test environment."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from swarmbus.bus import free_port

SWARMBUS = str(Path(sys.executable).with_name("swarmbus"))
FIXTURES = Path(__file__).parent / "fixtures"


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 120.0,
            check: bool = False) -> subprocess.CompletedProcess[str]:
    """Run ``swarmbus ARGS`` and capture its output."""
    proc = subprocess.run([SWARMBUS, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "COLUMNS": "200"})
    if check and proc.returncode != 0:
        raise AssertionError(f"swarmbus {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    return proc


def pip_install(src: Path, tmp: Path) -> None:
    """Build and install a distribution from a copy of ``src`` (the build leaves nothing in the repo)."""
    work = tmp / src.name
    shutil.copytree(src, work)
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", str(work)],
                   check=True, capture_output=True, timeout=300)


def pip_uninstall(name: str) -> None:
    subprocess.run([sys.executable, "-m", "pip", "uninstall", "-q", "-y", name], capture_output=True, timeout=120)


@pytest.fixture(scope="session")
def walker_dist(tmp_path_factory: pytest.TempPathFactory):
    """The throwaway third-party distribution 'swarmbus-walker' (plugins walker and homing), installed."""
    pip_install(FIXTURES / "thirdparty", tmp_path_factory.mktemp("walker"))
    yield "swarmbus-walker"
    pip_uninstall("swarmbus-walker")


@pytest.fixture
def port() -> int:
    return free_port()
