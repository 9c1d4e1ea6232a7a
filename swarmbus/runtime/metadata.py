"""What a run records about itself besides its messages: the source revision it ran."""

from __future__ import annotations

import subprocess
from pathlib import Path


def git_revision(cwd: Path | None = None) -> str:
    """The git revision of the source tree (with '-dirty' if modified), or 'unknown'."""
    try:
        rev = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=12"], cwd=cwd or Path(__file__).parent,
                             capture_output=True, text=True, timeout=5)
        return rev.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
