"""The planner plugins: ORRT* (the paper's planner), OMPL's RRT* (the paper's baseline), any OMPL planner by
name, and the exact visibility-graph reference. They differ only in their planning function."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from swarmbus.contract.plugin import param

from .base import PlannerPlugin, Solution
from .geometry import Workspace, path_length
from .ompl_backend import PLANNERS, SIMPLIFY, UNUSABLE, plan_ompl
from .orrt import orrt_star, orrt_star_warm
from .visgraph import cached_graph


class ORRTStar(PlannerPlugin):
    """ORRT*, the paper's optimised RRT* (Section II-A, Algorithm 1), with exact collision checks, and warm
    replanning from the previous cycle's path for live replanning against moving targets.

    Algorithm 1 step by step (every plan from scratch, a "cold" plan): CollisionBufferLayer sets
    sigma_h = c_h * l_s / 2 (eq. 1) around every wall and the border. The tree grows from the swarm for
    ``K`` iterations: Sample draws a free point (the goal with probability ``goal_bias``; a point closer than
    ``min_spacing_um`` to the tree is dropped, as it would only thicken the tree where it already is),
    Nearest finds the closest node, Steer moves at most ``step_um`` towards the sample, CollisionCheck tests
    the segment exactly against the buffered walls (keeping the longest free part of the step), NearArea
    gathers the nodes within ``r``, ChooseParent picks the cheapest collision-free parent and Rewire
    reparents neighbours that become cheaper. The goal joins the tree when a new node sees it within ``r``;
    if no path exists after ``K`` iterations the tree keeps growing up to ``K_max``. Once the path is found,
    HomotopyChoice (beyond the paper, ``homotopy_choice``) picks the better side of every wall: nodes on the
    buffer's edge around the wall corners inside the informed ellipse of the tree's path length, linked to
    each other, to start and goal and to the tree's nodes, give the shortest route over tree and corners
    (the tree alone often passes a wall on the wrong side: a door or a gap chosen by sample order). Then
    TriangleInequality (eqs. 2-3) replaces two sides of a triangle by the third wherever that side is
    collision-free, over all pairs of path nodes; BiasedSampling places nodes on the edge of the buffer
    around the wall corners the path bends at (as close to the walls as the buffer allows);
    TriangleInequality runs again over these nodes; Smoothing cuts the remaining corners (Chaikin) where the
    cut keeps the buffer; the smoothed path is checked again and replaced by the unsmoothed one if it
    collides. Each post-processing step can be switched off to study it alone. The iteration budget makes a
    query reproducible for a seed, whatever the machine's speed; ``lookahead`` batches the geometry of
    several samples without changing the tree.

    Warm replanning (``reuse_previous``, off by default: every cycle runs Algorithm 1): the node keeps each target's last path. After small moves of
    swarm and target the route around the walls is usually the same, so instead of a new tree the previous
    path is reduced to the wall corners it bends around, framed by the new swarm position and target, and
    BiasedSampling, TriangleInequality over the biased nodes and Smoothing rebuild the path through them (a
    few ms instead of a tree). The new start joins the first of these corners it sees (corners already
    passed drop out; the goal likewise), every side is checked exactly, and when no such path exists or it
    is longer than the previous path plus the moves of swarm and target by more than ``warm_slack``, the
    target is planned cold. So that the route can switch when a shorter corridor opens, after
    ``cold_every`` warm replans a target is also planned cold (one target per cycle) and the shorter of the
    two paths is kept; a new target gets this second opinion already after its first warm replan, since a
    cold plan occasionally takes a longer corridor than the best.
    """

    name = "orrt_star"

    @dataclass
    class Params:
        c_h: float = param(1.75, "buffer factor c_h of eq. 1 (paper: 1.5-2); sigma_h = c_h * l_s / 2",
                           ge=0.0, le=4.0)
        K: int = param(60, "iterations K of Algorithm 1's loop (the tree grows on to K_max until it reaches the "
                               "goal; with homotopy_choice the route no longer depends on a dense tree)", ge=1)
        K_max: int = param(6000, "iteration cap while no path is found after K iterations", ge=1)
        r: float = param(600.0, "radius r of NearArea in um (also the goal connection radius)", ge=1.0)
        step_um: float = param(400.0, "maximum Steer step in um", ge=1.0)
        goal_bias: float = param(0.1, "probability that Sample returns the goal", ge=0.0, le=1.0)
        min_spacing_um: float = param(50.0, "Sample drops points closer than this to the tree (0: keep all)",
                                      ge=0.0)
        homotopy_choice: bool = param(True, "beyond the paper: take the shortest route over every collision-free "
                                            "pair of tree nodes within r, not only the tree's edges, so the "
                                            "route passes each wall on the better side")
        triangle_inequality: bool = param(True, "run TriangleInequality (eqs. 2-3) on the tree's path")
        biased_sampling: bool = param(True, "run BiasedSampling near the walls and TriangleInequality again")
        smoothing: bool = param(True, "run Smoothing (corner cutting that keeps the buffer)")
        bias_radius_um: float = param(0.0, "BiasedSampling uses wall corners within sigma_h + this of a path "
                                           "node; 0 means r", ge=0.0)
        bias_gap_um: float = param(0.0, "distance of biased nodes outside the buffer; 0 means 1 % of "
                                        "sigma_h (at least 0.5 um)", ge=0.0)
        bias_window: int = param(2, "biased nodes connect to the nodes of this many following path nodes",
                                 ge=1)
        smooth_iterations: int = param(2, "Smoothing passes", ge=0)
        smooth_max_cut_um: float = param(20.0, "Smoothing moves a corner by at most this much", ge=0.0)
        reuse_previous: bool = param(False, "warm-start each replan from the previous cycle's path to the same "
                                           "target (see above); false plans every cycle from scratch")
        cold_every: int = param(20, "with reuse_previous, also plan a target from scratch after its first and "
                                    "after this many warm replans, keeping the shorter path (at most one "
                                    "such plan per cycle; 0: only when the warm start fails)", ge=0)
        warm_slack: float = param(0.02, "a warm replan longer than the previous path plus the moves of start "
                                         "and goal by more than this fraction falls back to a cold plan",
                                  ge=0.0)
        lookahead: int = param(16, "samples whose Nearest, Steer and CollisionCheck are batched (the tree "
                                   "is the same for every value; only the speed changes)", ge=1, le=1024)

    @classmethod
    def hint_interval(cls, params: Any) -> int | None:
        return int(params.cold_every) if params.reuse_previous else None

    @classmethod
    def solve(cls, params: Any, ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, seed: int,
              hint: np.ndarray | None, fresh: bool = False) -> Solution:
        post = dict(r=params.r, triangle=params.triangle_inequality, biased=params.biased_sampling,
                    smooth=params.smoothing, bias_radius_um=params.bias_radius_um, bias_gap_um=params.bias_gap_um,
                    bias_window=params.bias_window, smooth_iterations=params.smooth_iterations,
                    smooth_max_cut_um=params.smooth_max_cut_um)
        warm = None
        if params.reuse_previous and hint is not None and len(hint) >= 2:
            warm_post = {k: v for k, v in post.items() if k != "triangle"}
            warm = orrt_star_warm(ws, hint, start, goal, sigma_um, slack=params.warm_slack, **warm_post)
            if warm is not None and not fresh:
                return Solution(warm.points, True, warm.tree_size, 0, warm.postprocess_time_s, warm.stage_lengths,
                                warm=True)
        res = orrt_star(ws, start, goal, sigma_um, np.random.default_rng(seed), K=params.K, K_max=params.K_max,
                        step_um=params.step_um, goal_bias=params.goal_bias, lookahead=params.lookahead,
                        min_spacing_um=params.min_spacing_um, homotopy=params.homotopy_choice, **post)
        if warm is not None and (not res.success or path_length(warm.points) < path_length(res.points)):
            res = warm  # the fresh plan found no shorter route than the previous one
        reason = "" if res.success else (
            f"ORRT*'s tree grew {res.iterations} iterations (K_max = {params.K_max}) without reaching the goal "
            f"{sigma_um:.0f} um from every wall; the goal may be walled off, or raise K_max")
        return Solution(res.points, res.success, res.tree_size, res.iterations, res.postprocess_time_s,
                        res.stage_lengths, reason=reason)


@dataclass
class OMPLBudget:
    """The query budget and tree settings every OMPL planner plugin shares (one definition for both)."""

    iterations: int = param(2000, "planner iterations (termination condition checks); the query goes on past "
                                  "them until a first solution or max_time_s", ge=1)
    max_iterations: int = param(0, "hard cap on planner iterations even without a solution (0: none); "
                                   "iterations = max_iterations = N is a deterministic budget of N iterations",
                                ge=0)
    cpu_budget_s: float = param(0.0, "CPU-time budget of the planning thread in s instead of iterations (0: "
                                     "iterations); load-independent, not reproducible to the iteration", ge=0.0)
    time_budget_s: float = param(0.0, "wall-clock budget in s instead of iterations (0: iterations)", ge=0.0)
    max_time_s: float = param(5.0, "with iterations: give up after this much CPU time without a solution",
                              ge=0.0)
    range_um: float = param(0.0, "maximum extension of a tree edge in um (0: OMPL's default)", ge=0.0)
    goal_bias: float = param(0.05, "probability of sampling the goal", ge=0.0, le=1.0)


class RRTStar(PlannerPlugin):
    """OMPL's RRTstar as the paper's basic RRT* (Fig. 6): no collision buffer by default, as in the paper.

    States and motions are checked exactly (an exact segment test replaces OMPL's sampled motion check,
    which cuts corners). The query ends after ``iterations`` planner iterations (reproducible for a seed:
    OMPL's RNG is seeded per query; with ``max_iterations`` the same number also caps a query without a
    solution), or after ``cpu_budget_s`` of CPU time or ``time_budget_s`` of wall time when positive. Set
    ``c_h`` > 0 to plan with the buffer sigma_h = c_h * l_s / 2; ``simplify`` applies OMPL's path
    simplification. Reference-leak warnings of the OMPL bindings at exit are suppressed.
    """

    name = "rrt_star"
    planner = "RRTstar"

    @dataclass
    class Params(OMPLBudget):
        c_h: float = param(0.0, "buffer factor c_h of eq. 1; 0 plans without buffer like the paper's RRT*",
                           ge=0.0, le=4.0)
        simplify: str = param("none", "path simplification: none, reduce (shortcuts) or bspline",
                              choices=SIMPLIFY)

    @classmethod
    def solve(cls, params: Any, ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, seed: int,
              hint: np.ndarray | None, fresh: bool = False) -> Solution:
        res = plan_ompl(ws, start, goal, sigma_um, getattr(params, "planner", cls.planner), seed,
                        iterations=params.iterations, time_budget_s=params.time_budget_s,
                        max_time_s=params.max_time_s, cpu_budget_s=params.cpu_budget_s,
                        max_iterations=params.max_iterations,
                        range_um=params.range_um, goal_bias=params.goal_bias, simplify=params.simplify)
        reason = "" if res.success else (
            f"OMPL's {getattr(params, 'planner', cls.planner)} found no path that keeps {sigma_um:.0f} um from "
            f"every wall: " + _spent(params, res.iterations))
        return Solution(res.points, res.success, res.tree_size, res.iterations, res.simplify_time_s, reason=reason)


def _spent(params: Any, iterations: int) -> str:
    """Which budget of an OMPL query ran out, for the reason of a failed plan."""
    if params.cpu_budget_s > 0:
        return f"the CPU-time budget cpu_budget_s = {params.cpu_budget_s:g} s ran out"
    if params.time_budget_s > 0:
        return f"the wall-clock budget time_budget_s = {params.time_budget_s:g} s ran out"
    if 0 < params.max_iterations < iterations:
        return f"the iteration budget max_iterations = {params.max_iterations} ran out"
    return (f"{iterations} iterations and max_time_s = {params.max_time_s:g} s of CPU time ran out; the goal may "
            f"be walled off, or raise max_time_s")


class OMPLPlanner(RRTStar):
    """Any OMPL geometric planner by name (RRTstar, InformedRRTstar, SORRTstar, BITstar, RRTConnect, RRT, FMT,
    BFMT, KPIECE1, ...), in the same buffered space as ORRT* by default, with exact motion checks.

    ``iterations`` counts termination-condition checks (one per iteration for the tree planners; planners
    that do not optimise stop at their first solution), ``max_iterations`` caps it even without a solution,
    ``cpu_budget_s`` > 0 uses CPU time and ``time_budget_s`` > 0 wall time instead.
    ``simplify = "bspline"`` is OMPL's shortcutting followed by B-spline smoothing. AORRTC (crashes on mazes)
    and PRM/PRMstar (their roadmap thread deadlocks with a Python validity checker) are not offered.
    """

    name = "ompl"

    @dataclass
    class Params(OMPLBudget):
        planner: str = param("BITstar", "OMPL geometric planner; left out: " + "; ".join(
            f"{name} ({why})" for name, why in UNUSABLE.items()), choices=PLANNERS)
        c_h: float = param(1.75, "buffer factor c_h of eq. 1; sigma_h = c_h * l_s / 2", ge=0.0, le=4.0)
        simplify: str = param("bspline", "path simplification: none, reduce (shortcuts) or bspline",
                              choices=SIMPLIFY)


class VisGraph(PlannerPlugin):
    """The exact shortest path in the buffered configuration space: visibility graph plus Dijkstra.

    The free region keeps sigma_h = c_h * l_s / 2 from walls and border; its round corners are polygons with
    ``quad_segs`` sides per quarter circle that circumscribe the true arcs, so the path always keeps the
    buffer; along an arc it is longer than the true optimum by at most tan(x) / x - 1 with
    x = pi / (4 quad_segs) (0.08 % at 16), and a whole path by much less.
    The graph joins the reflex vertices of the region along bitangent, collision-free lines; it is built
    once per workspace and buffer. Deterministic; used as the yardstick of ``swarmbus bench planners``.
    """

    name = "visgraph"

    @dataclass
    class Params:
        c_h: float = param(1.75, "buffer factor c_h of eq. 1; sigma_h = c_h * l_s / 2", ge=0.0, le=4.0)
        quad_segs: int = param(16, "polygon sides per quarter circle of a rounded buffer corner", ge=2, le=256)

    @classmethod
    def solve(cls, params: Any, ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, seed: int,
              hint: np.ndarray | None, fresh: bool = False) -> Solution:
        graph = cached_graph(ws, float(sigma_um), int(params.quad_segs))
        pts = graph.shortest_path(start, goal)
        if pts is None:
            return Solution(np.asarray([start]), False, len(graph.vertices))
        return Solution(pts, True, len(graph.vertices))


PLANNER_PLUGINS = (ORRTStar, RRTStar, OMPLPlanner, VisGraph)
