"""The planner benchmark: worlds x queries x seeds x planners, each planner reached only through the contract's
single-query interface (:mod:`swarmbus.contract.planning`), so a third-party planner enters it like a builtin.

Every run records what OMPL's benchmark logs record (time, solved, length, graph states, clearance, status)
and the length's ratio to the exact optimum of a reference planner (``visgraph`` by default), measured on
the same query. Clearance is measured here from the returned path and the world's walls, not taken from the
planner. Each query is planned twice: *cold*, on a freshly loaded world (every cache a planner keeps per
world, such as a workspace index or a visibility graph, is built inside the timed call), and *warm*, the
same query again on the same world object. Runs are grouped by world family: the hand-made builtin mazes,
files, and each kind of generated world (:func:`resolve_worlds`), so a planner tuned to one family shows it.
:mod:`swarmbus.analysis.ompl_log` writes the runs as OMPL benchmark logs.
"""

from __future__ import annotations

import math
import statistics
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from swarmbus.config.registry import registry
from swarmbus.config.world import World
from swarmbus.config.world_source import open_world
from swarmbus.contract.errors import SwarmbusError, unknown_name_message
from swarmbus.contract.params import build_params
from swarmbus.contract.planning import PlanResult, query_planner

#: Seeds and arena of the generated benchmark corpus (every registered generator kind at each seed).
CORPUS_SEEDS = (1, 2, 3)
CORPUS_SIZE_UM = (2500.0, 2500.0)
#: The hand-made builtin worlds of ``--worlds builtin``.
BUILTIN_WORLDS = ("maze-default", "maze-easy", "maze-hard")
#: A path may come this much closer to a wall than the buffer and still count as keeping it (rounding).
CLEARANCE_TOL_UM = 0.5


@dataclass
class WorldCase:
    """One benchmark world: a factory that loads it afresh (for cold runs), its name and its family."""

    name: str
    family: str
    load: Callable[[], World]


@dataclass
class PlannerSpec:
    """One planner configuration: a registered planner name and parameter values, with its label."""

    label: str
    name: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class Run:
    """One query of one planner configuration (cold and warm), judged against the reference optimum."""

    world: str
    family: str
    query: int
    seed: int
    planner: str
    solved: bool
    length_um: float
    optimum_um: float
    ratio: float
    time_s: float
    warm_time_s: float
    cpu_s: float
    graph_states: int
    clearance_um: float
    sigma_um: float
    keeps_buffer: bool
    reason: str = ""
    crashed: bool = False


def parse_planner(text: str) -> PlannerSpec:
    """``NAME``, ``NAME:KEY=VALUE,KEY=VALUE`` or the shorthand ``ompl:BITstar`` (``planner=BITstar``).

    Values are TOML literals (numbers, true/false) or bare words."""
    import tomllib

    name, _, rest = text.partition(":")
    params: dict[str, Any] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            key, value = "planner", item
        try:
            params[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            params[key.strip()] = value.strip()
    return PlannerSpec(text, name.strip(), params)


def planner_class(name: str) -> type:
    """The registered planner plugin ``name`` with a single-query interface, or a clear error."""
    planners = {n: p.cls for n, p in registry().plugins.items() if p.kind == "planner"}
    if name not in planners:
        raise SwarmbusError(f"--planner: {unknown_name_message('planner', name, sorted(planners))}")
    if query_planner(planners[name]) is None:
        raise SwarmbusError(f"--planner {name!r}: this planner plugin offers no single-query interface "
                            f"(plan_once, see swarmbus.contract.planning); it only runs as a node.")
    return planners[name]


def generated_world(kind: str, seed: int, size_um: tuple[float, float] = CORPUS_SIZE_UM) -> World:
    """A world from the registered generator ``kind`` (hook ``register_world_generators``)."""
    gens = registry().world_generators
    if kind not in gens:
        raise SwarmbusError(unknown_name_message("world generator", kind, sorted(gens)))
    return gens[kind](int(seed), (float(size_um[0]), float(size_um[1])))


def resolve_worlds(specs: Sequence[str]) -> list[WorldCase]:
    """Benchmark worlds from ``--worlds`` values: ``builtin`` (the hand-made mazes), ``corpus`` (every
    registered generator kind at :data:`CORPUS_SEEDS`), ``gen:KIND:SEED`` (one generated world), a
    registered world name, or a world file (TOML or image); the family is ``builtin``, ``file`` or the
    generator's kind."""
    out: list[WorldCase] = []
    for spec in specs:
        if spec == "builtin":
            out.extend(WorldCase(n, "builtin", registry().worlds[n]) for n in BUILTIN_WORLDS
                       if n in registry().worlds)
        elif spec == "corpus":
            for kind in sorted(registry().world_generators):
                out.extend(WorldCase(f"gen-{kind}-{s}", kind, _generator(kind, s)) for s in CORPUS_SEEDS)
        elif spec.startswith("gen:"):
            parts = spec.split(":")
            if len(parts) != 3 or not parts[2].isdigit():
                raise SwarmbusError(f"--worlds {spec!r}: expected gen:KIND:SEED, e.g. gen:rooms:4.")
            generated_world(parts[1], int(parts[2]))  # fail early on an unknown kind
            out.append(WorldCase(f"gen-{parts[1]}-{parts[2]}", parts[1], _generator(parts[1], int(parts[2]))))
        elif spec in registry().worlds:
            out.append(WorldCase(spec, "builtin", registry().worlds[spec]))
        else:
            if not Path(spec).exists():
                raise SwarmbusError(f"--worlds {spec!r}: no such file, and not builtin, corpus, gen:KIND:SEED or "
                                    f"a registered world ({', '.join(sorted(registry().worlds))}).")
            out.append(WorldCase(Path(spec).stem, "file", lambda spec=spec: open_world(spec)))
    return out


def _generator(kind: str, seed: int) -> Callable[[], World]:
    return lambda: generated_world(kind, seed)


def path_clearance_um(world: World, points: Sequence[Sequence[float]]) -> float:
    """The least distance of a polyline to any wall or the arena border (0 when it leaves the arena)."""
    pts = np.asarray(points, float).reshape(-1, 2)
    if len(pts) == 0:
        return 0.0
    x, y = pts[:, 0], pts[:, 1]
    border = float(np.min(np.minimum(np.minimum(x, world.width_um - x), np.minimum(y, world.height_um - y))))
    if not world.walls:
        return max(border, 0.0)
    geom = shapely.LineString(pts) if len(pts) > 1 else shapely.Point(pts[0])
    return max(min(border, float(shapely.distance(world.geometry(), geom))), 0.0)


def segment_clear(world: World, a: np.ndarray, b: np.ndarray, sigma_um: float) -> bool:
    """Whether the straight segment a-b keeps ``sigma_um`` from every wall and the border."""
    return path_clearance_um(world, [a, b]) >= sigma_um


def make_queries(world: World, sigma_um: float, count: int, seed: int,
                 reference: Callable[[np.ndarray, np.ndarray], PlanResult]) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` start-goal pairs that keep the buffer, lie far apart and cannot see each other, and that the
    reference planner connects; the first starts at the world's suggested start when it has one."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform([0, 0], [world.width_um, world.height_um], size=(3000, 2))
    pts = pts[world.distance_to_walls_um(pts) >= sigma_um + 1.0]
    diag = float(math.hypot(world.width_um, world.height_um))
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    if world.start_um is not None and len(pts) and \
            world.distance_to_walls_um(np.array([world.start_um]))[0] >= sigma_um + 1.0:
        s = np.array(world.start_um, float)
        for g in pts[np.argsort(-np.linalg.norm(pts - s, axis=1))][:20]:
            if reference(s, g).success:
                pairs.append((s, g))
                break
    for _ in range(400):
        if len(pairs) >= count or len(pts) < 2:
            break
        a, b = pts[rng.integers(len(pts), size=2)]
        if np.linalg.norm(a - b) < 0.4 * diag or segment_clear(world, a, b, sigma_um):
            continue
        if reference(a, b).success:
            pairs.append((a, b))
    return pairs[:count]


def build_planner(spec: PlannerSpec, c_h: float) -> tuple[type, Any]:
    """The planner class and its built params: ``c_h`` applies to every planner that has such a parameter
    unless the spec sets it."""
    cls = planner_class(spec.name)
    values = dict(spec.params)
    fields = getattr(cls.Params, "__dataclass_fields__", {})
    if "c_h" in fields:
        values.setdefault("c_h", c_h)
    return cls, build_params(cls, values, where=f"--planner {spec.label}: parameter 'params")


def _plan(cls: type, params: Any, world: World, s: np.ndarray, g: np.ndarray, l_s: float,
          seed: int) -> tuple[PlanResult | None, float, float, str]:
    """One timed query: result (None if the planner raised), wall time, CPU time, error text."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = cls.plan_once(params, world, (float(s[0]), float(s[1])), (float(g[0]), float(g[1])), l_s, seed)
        err = ""
    except Exception as exc:  # a planner's bug is a failed run, not a failed benchmark
        res, err = None, f"{type(exc).__name__}: {exc} ({traceback.format_exc(limit=-1).strip().splitlines()[-2]})"
    return res, time.perf_counter() - t0, time.process_time() - c0, err


def bench_planners(worlds: Sequence[WorldCase], planners: Sequence[PlannerSpec], *, seeds: int = 2,
                   queries: int = 3, swarm_length_um: float = 200.0, c_h: float = 1.75,
                   reference: str = "visgraph", warm: bool = True,
                   progress: Callable[[int, int, str], None] | None = None) -> list[Run]:
    """Plan every query of every world with every planner and seed, cold and warm; see the module's doc.

    The buffer is sigma_h = c_h * l_s / 2; ``c_h`` is passed to every planner that has that parameter (a
    spec may override it: ``rrt_star:c_h=0`` plans without buffer, and its runs are not held to it).
    ``warm = False`` skips the warm repeat."""
    ref_cls, ref_params = build_planner(PlannerSpec(reference, reference), c_h)
    sigma = c_h * swarm_length_um / 2.0
    built = [(spec, *build_planner(spec, c_h)) for spec in planners]
    jobs: list[tuple[WorldCase, int, np.ndarray, np.ndarray, float]] = []
    for wi, case in enumerate(worlds):
        world = case.load()
        pairs = make_queries(world, sigma, queries, 7919 * (wi + 1) + len(case.name),
                             lambda a, b, world=world: ref_cls.plan_once(ref_params, world, tuple(a), tuple(b),
                                                                        swarm_length_um, 0))
        if not pairs:
            raise SwarmbusError(f"world {case.name}: no start-goal pair keeps the buffer of {sigma:g} um and is "
                                f"connected; is the world walled off for a swarm of {swarm_length_um:g} um?")
        for qi, (s, g) in enumerate(pairs):
            opt = ref_cls.plan_once(ref_params, world, tuple(s), tuple(g), swarm_length_um, 0)
            jobs.append((case, qi, s, g, opt.length_um if opt.success else float("nan")))
    total = len(jobs) * len(built) * seeds
    runs: list[Run] = []
    for case, qi, s, g, optimum in jobs:
        for spec, cls, params in built:
            for seed in range(seeds):
                if progress:
                    progress(len(runs), total, f"{case.name} q{qi} s{seed} {spec.label}")
                world = case.load()  # a fresh world object: nothing cached for the cold run
                res, wall, cpu, err = _plan(cls, params, world, s, g, swarm_length_um, seed)
                warm_wall = _plan(cls, params, world, s, g, swarm_length_um, seed)[1] if warm else float("nan")
                runs.append(_judge(case, qi, seed, spec, params, world, res, wall, cpu, err, warm_wall, optimum,
                                   sigma, swarm_length_um))
    if progress:
        progress(total, total, "done")
    return runs


def _judge(case: WorldCase, qi: int, seed: int, spec: PlannerSpec, params: Any, world: World,
           res: PlanResult | None, wall: float, cpu: float, err: str, warm_wall: float, optimum: float,
           sigma: float, l_s: float) -> Run:
    own_sigma = float(getattr(params, "c_h", 0.0)) * l_s / 2.0 if hasattr(params, "c_h") else sigma
    if res is None:
        return Run(case.name, case.family, qi, seed, spec.label, False, float("nan"), optimum, float("nan"), wall,
                   warm_wall, cpu, 0, 0.0, own_sigma, False, err, crashed=True)
    solved = bool(res.success) and len(res.points_um) >= 2
    clearance = path_clearance_um(world, res.points_um) if solved else 0.0
    keeps = solved and clearance >= own_sigma - CLEARANCE_TOL_UM  # the queries' ends keep the buffer
    length = float(res.length_um) if solved else float("nan")
    return Run(case.name, case.family, qi, seed, spec.label, solved, length, optimum,
               length / optimum if solved and optimum > 0 else float("nan"), wall, warm_wall, cpu,
               int(res.tree_size), clearance, own_sigma, bool(keeps), res.reason)


def _median(values: Sequence[float]) -> float:
    v = [x for x in values if np.isfinite(x)]
    return statistics.median(v) if v else float("nan")


def _max(values: Sequence[float]) -> float:
    v = [x for x in values if np.isfinite(x)]
    return max(v) if v else float("nan")


def summarize(runs: Sequence[Run], by_family: bool = True) -> list[dict[str, Any]]:
    """One row per family (or ``all``) and planner: success, ratio to the optimum (median, worst), cold and
    warm plan time (median, worst) and the cold plan's CPU time (what it takes on an idle machine; the wall
    time also counts waiting for a core on a busy one), buffer kept, crashes."""
    groups: dict[tuple[str, str], list[Run]] = {}
    for r in runs:
        groups.setdefault((r.family if by_family else "all", r.planner), []).append(r)
    rows = []
    for (family, planner), rs in groups.items():
        ok = [r for r in rs if r.solved]
        rows.append({"family": family, "planner": planner, "runs": len(rs), "success": len(ok) / len(rs),
                     "ratio_median": _median([r.ratio for r in ok]), "ratio_worst": _max([r.ratio for r in ok]),
                     "cold_median_s": _median([r.time_s for r in rs]), "cold_max_s": _max([r.time_s for r in rs]),
                     "cpu_median_s": _median([r.cpu_s for r in rs]), "cpu_max_s": _max([r.cpu_s for r in rs]),
                     "warm_median_s": _median([r.warm_time_s for r in rs]),
                     "warm_max_s": _max([r.warm_time_s for r in rs]),
                     "buffer_kept": sum(r.keeps_buffer for r in ok) / len(ok) if ok else float("nan"),
                     "crashed": sum(r.crashed for r in rs)})
    return rows


def markdown(rows: Sequence[dict[str, Any]]) -> str:
    """The summary rows as a Markdown table (docs/planners.md)."""
    head = ("| family | planner | runs | success | ratio median | ratio worst | cold median | cold worst | "
            "cold CPU median | cold CPU worst | warm median | warm worst | buffer kept |")
    lines = [head, "|" + "---|" * 13]
    for r in rows:
        lines.append(f"| {r['family']} | {r['planner']} | {r['runs']} | {100 * r['success']:.0f} % | "
                     f"{r['ratio_median']:.4f} | {r['ratio_worst']:.4f} | {1000 * r['cold_median_s']:.0f} ms | "
                     f"{1000 * r['cold_max_s']:.0f} ms | {1000 * r['cpu_median_s']:.0f} ms | "
                     f"{1000 * r['cpu_max_s']:.0f} ms | {1000 * r['warm_median_s']:.0f} ms | "
                     f"{1000 * r['warm_max_s']:.0f} ms | {100 * r['buffer_kept']:.0f} % |")
    return "\n".join(lines)


def eta(runs: Sequence[Run], orrt: str = "orrt_star") -> list[dict[str, Any]]:
    """The paper's eta = l_RRT* / l_ORRT* per query and seed (both solved), for every other planner label,
    by family and over all: median, range and count."""
    base = {(r.world, r.query, r.seed): r.length_um for r in runs if r.planner == orrt and r.solved}
    groups: dict[tuple[str, str], list[float]] = {}
    for r in runs:
        key = (r.world, r.query, r.seed)
        if r.planner != orrt and r.solved and key in base:
            for family in (r.family, "all"):
                groups.setdefault((family, r.planner), []).append(r.length_um / base[key])
    return [{"family": f, "planner": p, "eta_median": statistics.median(v), "eta_min": min(v), "eta_max": max(v),
             "n": len(v)} for (f, p), v in groups.items()]
