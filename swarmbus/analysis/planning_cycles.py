"""How often the planner ran its full planning algorithm rather than a warm start from the previous path.

A planner that reuses paths (ORRT* with ``reuse_previous``) marks a plan rebuilt from the previous cycle's
path ``warm`` on ``candidates``; every other plan ran the planner from scratch (for ORRT*: Algorithm 1, the
whole tree). ``swarmbus report`` shows the share of plans and of planning cycles that did, so a run says
whether the live planner was the paper's planner.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def full_tree_share(candidates: Sequence[dict[str, Any]], add: Callable[..., None]) -> None:
    """Add the share of plans, and of cycles (``candidates`` messages with at least one plan), that ran the
    full planner; None for recordings made before plans carried ``warm``."""
    plans = [p for c in candidates for p in c.get("paths", [])]
    g = "planning"
    if not plans or not any("warm" in p for p in plans):
        add("plans_full_tree_share", "plans that ran the full planner (not warm-started)", None, "", g)
        return
    cold = [not p.get("warm", False) for p in plans]
    cycles = [c for c in candidates if c.get("paths")]
    full_cycles = sum(all(not p.get("warm", False) for p in c["paths"]) for c in cycles)
    add("plans_full_tree_share", "plans that ran the full planner (not warm-started)", sum(cold) / len(cold), "", g)
    add("cycles_full_tree_share", "planning cycles in which every plan ran the full planner",
        full_cycles / len(cycles), "", g)
