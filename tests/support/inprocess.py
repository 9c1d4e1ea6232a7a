"""The swarmbus console entry point run inside the test process (the registry loads once), for tests of
argument and profile checking that refuse before anything starts."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from swarmbus.cli import main


def cli_in_process(args: list[str], cwd: Path, capsys: pytest.CaptureFixture[str],
                   monkeypatch: pytest.MonkeyPatch) -> subprocess.CompletedProcess[str]:
    """``swarmbus ARGS`` through :func:`swarmbus.cli.main`, with its exit code, stdout and stderr."""
    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", ["swarmbus", *args])
    capsys.readouterr()
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, out.out, out.err)
