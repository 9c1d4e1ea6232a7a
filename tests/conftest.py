"""Shared fixtures: the swarmbus CLI as a subprocess, free loopback ports, and a third-party plugin
distribution built from tests/fixtures/thirdparty and installed for the test session.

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

from swarmbus.runtime.bus import free_port

SWARMBUS = str(Path(sys.executable).with_name("swarmbus"))
FIXTURES = Path(__file__).parent / "fixtures"


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 120.0, check: bool = False,
            extra_path: Path | None = None) -> subprocess.CompletedProcess[str]:
    """Run ``swarmbus ARGS`` and capture its output; ``extra_path`` goes in front of PYTHONPATH."""
    env = {**os.environ, "COLUMNS": "200"}
    if extra_path is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(extra_path), env.get("PYTHONPATH", "")) if p)
    proc = subprocess.run([SWARMBUS, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"swarmbus {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    return proc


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
