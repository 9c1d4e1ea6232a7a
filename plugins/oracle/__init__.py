"""The `oracle` metrics: each run's time until all targets were tracked as a ratio to the least possible time,
computed offline from the simulator's truth (see :mod:`.limit`), through the ``register_metrics`` hook."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from swarmbus.contract.hookspecs import hookimpl

from .limit import Limit, least_makespan, true_trajectories

__all__ = ["Limit", "least_makespan", "moving_speed", "oracle_metrics", "true_trajectories"]


def _simulator_params(profile: dict[str, Any]) -> dict[str, Any]:
    from swarmbus_plugins.simulator.node import SimulatorParams

    nodes = [n for n in profile.get("nodes", {}).values() if n.get("plugin") == "simulator"]
    if not nodes:
        raise LookupError("the recording's profile has no simulator node: the limit needs the simulator's truth")
    defaults = {k: getattr(SimulatorParams(), k) for k in SimulatorParams.__dataclass_fields__}
    return {**defaults, **nodes[0].get("params", {})}


def oracle_metrics(rec: Any, metrics: dict[str, float | None]) -> Iterable[tuple[str, str, float | None, str]]:
    """The limit of a simulated run and the run's ratio to it (see :mod:`.limit`)."""
    from swarmbus.config.registry import registry
    from swarmbus.config.world_source import resolve_world

    truth = sorted((m.data for m in rec.messages if m.topic == "truth"), key=lambda d: d["stamp_ns"])
    if not truth or not truth[0].get("targets"):
        raise LookupError("needs topic 'truth' with targets (a simulated run), which the recording does not contain")
    meta = rec.metadata.get("profile", {})
    if "resolved" not in meta:
        raise LookupError("the recording holds no resolved profile, so its world and plant are unknown")
    profile = json.loads(meta["resolved"])
    if "world" not in profile:
        raise LookupError("the recording's profile has no [world]")
    world = resolve_world(profile["world"], Path(meta.get("path", ".")).parent)
    sim = _simulator_params(profile)
    horizon = float(profile.get("clock", {}).get("duration_s") or 600.0) * 1.5
    first = truth[0]
    targets = [t for t in first["targets"] if t.get("active", True)]
    truths = true_trajectories(world, targets, horizon, float(sim["substep_s"]), float(sim["physics_um_per_px"]))
    length = float(sim["swarm_length_um"])
    contact = float(sim["contact_radius_um"]) or length / 2.0
    planner = registry().plugin("visgraph").cls
    params = planner.Params(c_h=2.0 * contact / length)

    def distance(a: Any, b: Any) -> float:
        res = planner.plan_once(params, world, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])), length)
        return res.length_um if res.success else math.inf

    start = (first["swarm"]["x_um"], first["swarm"]["y_um"])
    limit = least_makespan(distance, start, truths, float(sim["v_max_um_s"]), horizon)
    best = limit.makespan_s if math.isfinite(limit.makespan_s) else None
    run = metrics.get("all_tracked_s")
    yield ("oracle_all_tracked_s", "least possible time until all targets were tracked (oracle)", best, "s")
    yield ("oracle_ratio", "time until all were tracked / the oracle's", run / best if run and best else None, "")
    # The same ideal order at the speed this swarm actually moved at: what is left is the strategy's (and the
    # controller's) share, not the plant's speed.
    speed = moving_speed([(m["stamp_ns"] * 1e-9, m["swarm"]["x_um"], m["swarm"]["y_um"]) for m in truth])
    own = least_makespan(distance, start, truths, speed, horizon) if speed else None
    own_best = own.makespan_s if own is not None and math.isfinite(own.makespan_s) else None
    yield ("swarm_moving_speed_um_s", "the swarm's mean speed while moving (1 s windows over 5 um/s)", speed, "um/s")
    yield ("oracle_own_speed_s", "least possible time at the swarm's own mean speed (oracle)", own_best, "s")
    yield ("oracle_own_speed_ratio", "time until all were tracked / that oracle's",
           run / own_best if run and own_best else None, "")


def moving_speed(samples: list[tuple[float, float, float]], window_s: float = 1.0, floor_um_s: float = 5.0) -> float | None:
    """The mean of the swarm's speeds over consecutive ``window_s`` windows faster than ``floor_um_s``."""
    if len(samples) < 2:
        return None
    t = np.array([s[0] for s in samples])
    xy = np.array([s[1:] for s in samples])
    edges = np.searchsorted(t, np.arange(t[0], t[-1], window_s))
    d = np.hypot(*np.diff(xy[edges], axis=0).T) / np.maximum(np.diff(t[edges]), 1e-9)
    d = d[d > floor_um_s]
    return float(d.mean()) if len(d) else None


@hookimpl
def register_metrics(register: Callable[[str, Callable[..., Any]], None]) -> None:
    register("oracle", oracle_metrics)
