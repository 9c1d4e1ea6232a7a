"""The planner's single-query interface: one path between two points, outside any node.

``swarmbus plan``, ``swarmbus bench planners`` and any selector or tool that needs a path of its own reach a
planner through this interface, never through a planner's internals, so a third-party planner that
implements it works everywhere a builtin one does. A planner plugin implements it as a classmethod::

    @classmethod
    def plan_once(cls, params, world, start_um, goal_um, swarm_length_um, seed=0) -> PlanResult: ...

``params`` is the plugin's built ``Params``, ``world`` a :class:`swarmbus.config.world.World`, the points are
``(x, y)`` in micrometres and ``swarm_length_um`` the swarm length l_s that the collision buffer is made of
(eq. 1). The same arguments and seed must give the same path.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable


@dataclass
class PlanResult:
    """One planning query, with the figures OMPL's benchmark logs record; ``reason`` says why it failed."""

    points_um: list[tuple[float, float]]
    success: bool
    length_um: float
    time_s: float
    min_clearance_um: float = 0.0
    sigma_h_um: float = 0.0
    tree_size: int = 0
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        """The fields ``swarmbus plan --json`` prints."""
        return {"success": self.success, "path": [[float(x), float(y)] for x, y in self.points_um],
                "length_um": self.length_um, "time_s": self.time_s, "min_clearance_um": self.min_clearance_um,
                "sigma_h_um": self.sigma_h_um, "tree_size": self.tree_size, "reason": self.reason}


@runtime_checkable
class QueryPlanner(Protocol):
    """A planner plugin class that answers single queries (see the module's doc)."""

    @classmethod
    def plan_once(cls, params: Any, world: Any, start_um: Sequence[float], goal_um: Sequence[float],
                  swarm_length_um: float, seed: int = 0) -> PlanResult: ...


def query_planner(cls: type) -> QueryPlanner | None:
    """``cls`` as a :class:`QueryPlanner`, or None when it implements no single-query interface."""
    return cls if isinstance(cls, QueryPlanner) else None  # type: ignore[return-value]
