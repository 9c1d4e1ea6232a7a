"""OMPL geometric planners (pip package ``ompl`` 2, nanobind bindings) on a workspace with exact checks.

States are valid when they keep sigma_h from every wall; motions are checked by an exact segment test (a
:class:`ompl.base.MotionValidator` subclass), not OMPL's default sampled check, which lets paths cut wall
corners. Runs are reproducible: OMPL's RNG is seeded before every query and the termination condition
counts planner iterations unless a time budget is asked for: CPU time of the planning thread
(``cpu_budget_s``, independent of the machine's load but not of its speed, so not reproducible to the
iteration) or wall time (``time_budget_s``, which a loaded machine shortens).
"""

from __future__ import annotations

import atexit
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from .geometry import Workspace

#: The geometric planners of the installed OMPL (``ompl.geometric``, 2.0.1) that cannot work here, and why.
UNUSABLE = {"AORRTC": "segfaults on mazes",
            "PRM": "grows its roadmap in a second thread that calls the Python validity checker and deadlocks",
            "PRMstar": "as PRM, deadlocks in its roadmap thread"}
#: Every other geometric planner of the installed OMPL 2.0.1 bindings: each finds a path in maze-default with
#: the default settings (tests/test_planner_ompl.py).
PLANNERS = ("RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "RRTConnect", "RRT", "FMT", "BFMT", "KPIECE1",
            "BKPIECE1", "LBKPIECE1")
#: Planners that keep improving a solution until the budget ends (the others stop at the first solution).
OPTIMIZING = {"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "FMT", "BFMT"}
#: Planners that plan once over a fixed batch of samples: they run to the end of their batch (the iteration
#: count does not stop them) and, when the batch holds no path, again with twice the samples.
ONE_SHOT = {"FMT", "BFMT"}
SIMPLIFY = ("none", "reduce", "bspline")

_silenced = False


def _silence_exit_leak_warnings() -> None:
    """OMPL 2's nanobind bindings report leaked references when the interpreter exits; the bindings do not
    expose nanobind's switch, so stderr is pointed at /dev/null once every exit handler before ran."""
    global _silenced
    if _silenced:
        return
    _silenced = True

    def hush() -> None:
        try:
            sys.stderr.flush()
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
        except OSError:
            pass

    atexit.register(hush)


def _ompl():  # noqa: ANN202 - the modules are imported lazily: loading OMPL costs about 0.3 s
    _silence_exit_leak_warnings()
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LOG_NONE)
    return ob, og, ou


@dataclass
class OMPLResult:
    """The outcome of one OMPL query, with the figures of OMPL's benchmark logs."""

    points: np.ndarray
    success: bool
    tree_size: int
    iterations: int
    simplify_time_s: float
    approximate: bool = False


def plan_ompl(ws: Workspace, start: np.ndarray, goal: np.ndarray, sigma_um: float, planner: str, seed: int,
              *, iterations: int = 2000, time_budget_s: float = 0.0, max_time_s: float = 5.0, range_um: float = 0.0,
              goal_bias: float = 0.05, simplify: str = "none", cpu_budget_s: float = 0.0,
              max_iterations: int = 0) -> OMPLResult:
    """Plan with the OMPL geometric planner named ``planner`` in the buffered space of ``sigma_um``.

    The query ends after ``iterations`` evaluations of the termination condition (one per planner
    iteration for the tree planners) once a solution exists, or at the first solution for the planners that
    do not optimise; without a solution it goes on until ``max_time_s`` of CPU time, or until
    ``max_iterations`` (> 0) in all: ``iterations = max_iterations = N`` is a hard budget of exactly N
    iterations, the deterministic stand-in for a time budget (N calibrated by ``tools/bench_planners.py
    calibrate``). With ``cpu_budget_s`` > 0 it ends after that much CPU time of the planning thread instead,
    with ``time_budget_s`` > 0 after that much wall time (the time budgets take precedence, CPU first).
    ``simplify`` post-processes the solution: ``reduce`` (OMPL's reduceVertices shortcutting) or
    ``bspline`` (reduceVertices then smoothBSpline), every step checked by the exact motion validator.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown OMPL planner {planner!r}; known: {', '.join(PLANNERS)}")
    if simplify not in SIMPLIFY:
        raise ValueError(f"unknown simplification {simplify!r}; known: {', '.join(SIMPLIFY)}")
    ob, og, ou = _ompl()
    ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)  # OMPL rejects 0; seeds every RNG allocated from here on

    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, ws.width_um)
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, ws.height_um)
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def valid(state: object) -> bool:
        return ws.segment_valid((state[0], state[1]), (state[0], state[1]), sigma_um)  # type: ignore[index]

    class ExactMotion(ob.MotionValidator):
        def checkMotion(self, a: object, b: object) -> bool:  # noqa: N802 - OMPL's name
            return ws.segment_valid((a[0], a[1]), (b[0], b[1]), sigma_um)  # type: ignore[index]

    si.setStateValidityChecker(valid)
    validator = ExactMotion(si)
    si.setMotionValidator(validator)
    si.setup()

    pdef = ob.ProblemDefinition(si)
    s, g = space.allocState(), space.allocState()
    s[0], s[1] = float(start[0]), float(start[1])
    g[0], g[1] = float(goal[0]), float(goal[1])
    pdef.setStartAndGoalStates(s, g)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))

    algo = getattr(og, planner)(si)
    if range_um > 0 and hasattr(algo, "setRange"):
        algo.setRange(range_um)
    if hasattr(algo, "setGoalBias"):
        algo.setGoalBias(goal_bias)
    algo.setProblemDefinition(pdef)
    algo.setup()

    count = [0]
    if cpu_budget_s > 0:
        # The planning thread's CPU time: other processes on a loaded machine do not shorten the budget, and
        # neither do the node's own communication threads (time.process_time would count them).
        cpu_end = time.thread_time() + cpu_budget_s

        def out_of_cpu() -> bool:
            count[0] += 1
            return time.thread_time() >= cpu_end

        algo.solve(ob.PlannerTerminationCondition(out_of_cpu))
    elif time_budget_s > 0:
        algo.solve(ob.timedPlannerTerminationCondition(time_budget_s))
    else:
        # Chunks of ``iterations`` condition checks; most planners hand their solution to the problem
        # definition only when solve() returns, and continue their tree when it is called again, so the
        # query goes on chunk by chunk until a solution exists (reproducible) or max_time_s has passed.
        deadline = time.process_time() + max_time_s  # CPU time: a busy machine does not make a query fail
        chunk = [0]

        def done() -> bool:
            chunk[0] += 1
            count[0] += 1
            if planner not in OPTIMIZING and pdef.hasExactSolution():
                return True
            if planner not in ONE_SHOT and chunk[0] > iterations:
                return True
            if 0 < max_iterations < count[0]:
                return True
            return chunk[0] % 64 == 0 and time.process_time() > deadline

        while True:  # a fresh condition per chunk: a condition stays true once it was
            chunk[0] = 0
            algo.solve(ob.PlannerTerminationCondition(done))
            if pdef.hasExactSolution() or time.process_time() > deadline or 0 < max_iterations < count[0]:
                break
            if planner in ONE_SHOT and algo.getNumSamples() < 64000:  # retry with twice the samples
                algo.clear()
                algo.setNumSamples(2 * algo.getNumSamples())
                algo.setup()

    data = ob.PlannerData(si)
    algo.getPlannerData(data)
    tree_size = int(data.numVertices())
    if not pdef.hasExactSolution():
        return OMPLResult(np.asarray([start], float), False, tree_size, count[0], 0.0, pdef.hasApproximateSolution())
    path = pdef.getSolutionPath()
    t0 = time.perf_counter()
    if simplify != "none":
        simplifier = og.PathSimplifier(si)
        simplifier.reduceVertices(path)
        if simplify == "bspline":
            simplifier.smoothBSpline(path)
    simplify_time = time.perf_counter() - t0 if simplify != "none" else 0.0
    pts = np.array([(st[0], st[1]) for st in path.getStates()], float)
    return OMPLResult(pts, True, tree_size, count[0], simplify_time)
