"""Warm start is separate and visible: ORRT* plans cold by default, and the share of plans and cycles that
ran the full tree (what ``swarmbus report`` shows) follows from the ``warm`` flag on ``candidates``."""

from __future__ import annotations

import msgspec
from swarmbus_plugins.planners import ORRTStar

from swarmbus.analysis.planning_cycles import full_tree_share
from swarmbus.config.world import world_from_dict
from swarmbus.contract.messages import Swarm, Target, Targets
from swarmbus.contract.testing import make_plugin

WORLD = world_from_dict({"size_um": [2000, 1200], "walls": [{"rect": [600, 0, 700, 800]},
                                                            {"rect": [1300, 400, 1400, 1200]}]}, "s-maze")


def cycles(params: dict, n: int = 4) -> list[dict]:
    plugin, node = make_plugin(ORRTStar, {"K": 80, **params}, world=WORLD, seed=3)
    out = []
    for k in range(n):
        plugin.on_message("swarm", Swarm(stamp_ns=k, x_um=250.0 + 15 * k, y_um=250.0, length_um=120.0))
        plugin.on_message("targets", Targets(stamp_ns=k, targets=[
            Target(id=1, x_um=1800.0, y_um=200.0 + 10 * k, radius_um=100.0),
            Target(id=2, x_um=300.0, y_um=1000.0 - 10 * k, radius_um=100.0)]))
        plugin.on_tick(k)
        out.append(msgspec.to_builtins(node.last("candidates")))  # as the recording holds it
    return out


def shares(cands: list[dict]) -> dict[str, float | None]:
    got: dict[str, float | None] = {}
    full_tree_share(cands, lambda key, label, value, unit="", group="": got.__setitem__(key, value))
    return got


def test_cold_by_default_every_plan_runs_the_full_tree() -> None:
    got = shares(cycles({}))
    assert got == {"plans_full_tree_share": 1.0, "cycles_full_tree_share": 1.0}


def test_warm_start_is_an_option_and_its_share_is_reported() -> None:
    cands = cycles({"reuse_previous": True, "cold_every": 0})
    warm = [p["warm"] for c in cands for p in c["paths"]]
    assert warm[:2] == [False, False] and all(warm[2:])  # cold first, then rebuilt from the previous path
    got = shares(cands)
    assert got["plans_full_tree_share"] == 2 / 8 and got["cycles_full_tree_share"] == 1 / 4


def test_recordings_without_the_flag_report_nothing() -> None:
    assert shares([{"paths": [{"target_id": 1, "length_um": 5.0}]}]) == {"plans_full_tree_share": None}
