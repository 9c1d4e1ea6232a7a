"""What every planner plugin shares: one query with its measurements, and the planner node wrapper.

A planner plugin only supplies :meth:`PlannerPlugin.solve` (start and goal already valid, buffer given);
this module snaps a start or goal that lies inside the buffer to the buffer's edge, times the query,
measures length (eq. 5) and clearance, and on every tick replans from the latest swarm to each active
target and publishes one ``Candidates`` message.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from swarmbus.contract.messages import Aims, Candidates, PlannedPath, Swarm, Targets
from swarmbus.contract.planning import PlanResult
from swarmbus.contract.plugin import Plugin

from .geometry import Workspace, path_length
from .orrt import collision_buffer_layer


@dataclass
class Solution:
    """What a planning function returns for a query between two valid points."""

    points: np.ndarray
    success: bool
    tree_size: int = 0
    iterations: int = 0
    simplify_time_s: float = 0.0
    stages: dict[str, float] = field(default_factory=dict)
    #: Whether the path was replanned from the hint (a warm start) rather than from scratch.
    warm: bool = False
    #: Why no path was found, in the planner's own terms (empty: the generic reason applies).
    reason: str = ""


@dataclass
class PlanOutcome:
    """One planning query with OMPL-benchmark-style figures; ``points`` run from the start to the goal."""

    points: np.ndarray
    success: bool
    length_um: float
    time_s: float
    min_clearance_um: float
    sigma_um: float
    tree_size: int = 0
    iterations: int = 0
    simplify_time_s: float = 0.0
    stages: dict[str, float] = field(default_factory=dict)
    warm: bool = False
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        """The fields ``swarmbus plan --json`` prints."""
        return {"success": self.success, "path": [[float(x), float(y)] for x, y in self.points],
                "length_um": self.length_um, "time_s": self.time_s, "min_clearance_um": self.min_clearance_um}


_WORKSPACES: dict[int, tuple[Any, Workspace]] = {}


def workspace_of(world: Any) -> Workspace:
    """The planning workspace of a world, built once per world object (a few are kept)."""
    hit = _WORKSPACES.get(id(world))
    if hit is None or hit[0] is not world:
        if len(_WORKSPACES) > 8:
            _WORKSPACES.clear()
        hit = _WORKSPACES[id(world)] = (world, Workspace.from_world(world))
    return hit[1]


def query_seed(*parts: int) -> int:
    """A 32-bit seed derived deterministically from integers (node seed, cycle, target id)."""
    return int(np.random.SeedSequence([abs(int(p)) for p in parts]).generate_state(1)[0])


class PlannerPlugin(Plugin):
    """Base of the planner nodes: replans from the latest swarm to every active target at the node's rate.

    Inputs ``swarm`` and ``targets``; output ``candidates`` (one ``PlannedPath`` per active target, eqs.
    4-5). The buffer is sigma_h = c_h * l_s / 2 (eq. 1) with l_s the latest detected swarm length. A start
    or goal inside the buffer is joined to the nearest point on the buffer's edge by a first or last segment
    that may cross the buffer but not a wall. Planners that reuse paths (:meth:`hint_interval`) get each
    target's previous path as ``hint``; one target per cycle that has been replanned from its hint for a
    while (or once, for a new target) is also planned from scratch (``fresh``). Nothing is planned while the
    swarm is lost or no target is active (an empty ``candidates`` is published). Seeds derive from the node
    seed, the cycle and the target. A target named in a fresh ``aim`` message (a predictive selector's
    intercept point, see :class:`swarmbus.contract.messages.Aims`) is planned to its aim point instead of its
    detected position; ``goal_um`` says which.
    """

    kind: ClassVar[str] = "planner"
    inputs: ClassVar[tuple[str, ...]] = ("swarm", "targets", "aim")
    optional_inputs: ClassVar[tuple[str, ...]] = ("aim",)
    outputs: ClassVar[tuple[str, ...]] = ("candidates",)
    default_rate_hz: ClassVar[float] = 2.0
    reactive: ClassVar[bool] = False

    @classmethod
    def hint_interval(cls, params: Any) -> int | None:
        """Whether the node passes each target's previous path as ``hint``: None never; N > 0 passes it and
        asks for a ``fresh`` plan after the first and after N consecutive warm replans (one target per
        cycle); 0 never fresh."""
        return None

    @classmethod
    def solve(cls, params: Any, ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, seed: int,
              hint: np.ndarray | None, fresh: bool = False) -> Solution:
        """Plan between two points that respect the buffer; ``hint`` is the previous path to this goal, and
        ``fresh`` asks a planner that reuses it to plan from scratch as well."""
        raise NotImplementedError

    @classmethod
    def plan_query(cls, params: Any, ws: Workspace, start: Any, goal: Any, swarm_length_um: float, seed: int = 0,
                   hint: np.ndarray | None = None, fresh: bool = False) -> PlanOutcome:
        """One timed query from ``start`` to ``goal`` with the buffer of a swarm of ``swarm_length_um``."""
        t0 = time.perf_counter()
        sigma = collision_buffer_layer(params.c_h, swarm_length_um)
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        s, g = ws.snap(start, sigma), ws.snap(goal, sigma)
        if s is None or g is None:
            return PlanOutcome(start[None, :], False, 0.0, time.perf_counter() - t0, 0.0, sigma)
        sol = cls.solve(params, ws, s, g, sigma, seed, hint, fresh)
        pts = np.asarray(sol.points, float)
        if sol.success:
            if not np.array_equal(s, start):
                pts = np.concatenate([start[None, :], pts])
            if not np.array_equal(g, goal):
                pts = np.concatenate([pts, goal[None, :]])
        elapsed = time.perf_counter() - t0
        return PlanOutcome(pts, sol.success, path_length(pts) if sol.success else 0.0, elapsed,
                           ws.path_clearance(pts) if sol.success else 0.0, sigma, sol.tree_size, sol.iterations,
                           sol.simplify_time_s, sol.stages, sol.warm, sol.reason)

    @classmethod
    def plan_once(cls, params: Any, world: Any, start_um: Any, goal_um: Any, swarm_length_um: float,
                  seed: int = 0) -> PlanResult:
        """The contract's single query (:mod:`swarmbus.contract.planning`), with the reason of a failure.

        A start or goal that is not finite or lies outside the world fails without planning (a planner would
        otherwise connect it straight through the border)."""
        for what, xy in (("start", start_um), ("goal", goal_um)):
            x, y = (float(v) for v in xy)
            if not (math.isfinite(x) and math.isfinite(y) and 0 <= x <= world.width_um and 0 <= y <= world.height_um):
                return PlanResult([], False, 0.0, 0.0, reason=f"the {what} ({x:g}, {y:g}) um lies outside the world "
                                  f"(0..{world.width_um:g} x 0..{world.height_um:g} um)")
        ws = workspace_of(world)
        out = cls.plan_query(params, ws, start_um, goal_um, swarm_length_um, seed)
        reason = ""
        if not out.success:
            sigma = out.sigma_um
            if ws.snap(np.asarray(start_um, float), sigma) is None:
                reason = (f"the start {tuple(start_um)} um lies in a wall, outside the world or where no point "
                          f"{sigma:.0f} um from every wall (the buffer) can be reached")
            elif ws.snap(np.asarray(goal_um, float), sigma) is None:
                reason = (f"the goal {tuple(goal_um)} um lies in a wall, outside the world or where no point "
                          f"{sigma:.0f} um from every wall (the buffer) can be reached")
            elif out.reason:
                reason = out.reason
            else:
                reason = (f"{cls.name} found no path that keeps {sigma:.0f} um from every wall within its budget: "
                          f"the goal may be walled off, or the budget too small")
        return PlanResult([(float(x), float(y)) for x, y in out.points], out.success, out.length_um, out.time_s,
                          out.min_clearance_um, out.sigma_um, out.tree_size, reason)

    def start(self) -> None:
        self._swarm: Swarm | None = None
        self._targets: Targets | None = None
        self._aims: Aims | None = None
        self._ws: Workspace | None = None
        self._cycle = 0
        self._previous: dict[int, np.ndarray] = {}
        self._warm_count: dict[int, int] = {}  # consecutive warm replans per target
        self._reviewed: set[int] = set()  # targets whose first route got its fresh second opinion

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "swarm":
            self._swarm = msg
        elif topic == "targets":
            self._targets = msg
        elif topic == "aim":
            self._aims = msg

    def workspace(self) -> Workspace:
        """The workspace of the node's world, built on first use."""
        if self._ws is None:
            self._ws = Workspace.from_world(self.node.world)
        return self._ws

    @property
    def warm_counts(self) -> dict[int, int]:
        """Consecutive warm replans per target (0 after a plan from scratch)."""
        return self._warm_count

    def periodic_fresh(self, active: list[Any]) -> int | None:
        """The target planned from scratch this cycle although it has a previous path: of the targets with
        :meth:`hint_interval` consecutive warm replans, or with one (a second opinion on a new target's
        route), the one with the most (one per cycle at most)."""
        interval = self.hint_interval(self.params)
        if not interval:
            return None
        due = [t.id for t in active if t.id in self._previous
               and (self._warm_count.get(t.id, 0) >= interval
                    or (self._warm_count.get(t.id, 0) >= 1 and t.id not in self._reviewed))]
        return max(due, key=lambda i: (self._warm_count[i], -i)) if due else None

    def on_tick(self, now_ns: int) -> None:
        swarm, targets = self._swarm, self._targets
        parents = [m for m in (swarm, targets) if m is not None]
        active = [t for t in (targets.targets if targets else []) if t.active]
        if swarm is None or swarm.lost or not active:
            self.node.publish("candidates", Candidates(stamp_ns=now_ns, paths=[]), parents=parents)
            return
        self._cycle += 1
        ws = self.workspace()
        start = np.array([swarm.x_um, swarm.y_um])
        paths, sigma = [], 0.0
        fresh = self.periodic_fresh(active)
        reuse = self.hint_interval(self.params) is not None
        aims = self._aims
        aim_at = ({a.target_id: (a.x_um, a.y_um) for a in aims.aims}
                  if aims is not None and now_ns - aims.stamp_ns <= aims.valid_s * 1e9 else {})
        for target in active:
            goal = aim_at.get(target.id, (target.x_um, target.y_um))
            hint = self._previous.get(target.id) if reuse else None
            seed = query_seed(self.node.seed, self._cycle, target.id)
            out = self.plan_query(self.params, ws, start, goal, swarm.length_um, seed, hint,
                                  fresh=target.id == fresh)
            sigma = out.sigma_um
            if target.id == fresh:
                self._reviewed.add(target.id)
            if out.success:
                self._previous[target.id] = out.points
                self._warm_count[target.id] = self._warm_count.get(target.id, 0) + 1 if out.warm else 0
            else:
                self._previous.pop(target.id, None)
                self._warm_count.pop(target.id, None)
                self._reviewed.discard(target.id)
            paths.append(PlannedPath(target_id=target.id, points_um=[(float(x), float(y)) for x, y in out.points],
                                     length_um=out.length_um, plan_time_s=out.time_s, success=out.success,
                                     planner=self.name, tree_size=out.tree_size,
                                     min_clearance_um=out.min_clearance_um, warm=out.warm,
                                     goal_um=(float(goal[0]), float(goal[1]))))
        self.node.publish("candidates", Candidates(stamp_ns=now_ns, paths=paths, sigma_h_um=sigma), parents=parents)
