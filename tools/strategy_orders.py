"""Does a strategy visit the targets in the oracle's order? For every run of a study folder: the order in
which the run tracked the targets (truth ids) and the order of least makespan at the swarm's own moving
speed (the oracle of plugins/oracle, from the run's truth), and whether the first target agrees.

    nice -n 10 .venv/bin/python tools/strategy_orders.py study --json orders.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from swarmbus_plugins.oracle import least_makespan, moving_speed, true_trajectories

from swarmbus.config.registry import registry
from swarmbus.config.world_source import resolve_world
from swarmbus.record.mcap_file import read_recording


def orders(path: Path) -> dict:
    rec = read_recording(str(path), topics={"truth"})
    truth = sorted((m.data for m in rec.messages if m.topic == "truth"), key=lambda d: d["stamp_ns"])
    meta = rec.metadata["profile"]
    profile = json.loads(meta["resolved"])
    world = resolve_world(profile["world"], Path(meta.get("path", ".")).parent)
    tracked: dict[int, float] = {}
    for m in truth:
        for t in m["targets"]:
            if not t["active"] and t["id"] not in tracked:
                tracked[t["id"]] = (m["stamp_ns"] - truth[0]["stamp_ns"]) / 1e9
    run_order = sorted(tracked, key=tracked.get)
    truths = true_trajectories(world, truth[0]["targets"], 360.0)
    planner = registry().plugin("visgraph").cls
    params = planner.Params(c_h=1.0)

    def distance(a, b) -> float:  # type: ignore[no-untyped-def]
        res = planner.plan_once(params, world, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])), 200.0)
        return res.length_um if res.success else math.inf

    speed = moving_speed([(m["stamp_ns"] * 1e-9, m["swarm"]["x_um"], m["swarm"]["y_um"]) for m in truth]) or 40.0
    lim = least_makespan(distance, (truth[0]["swarm"]["x_um"], truth[0]["swarm"]["y_um"]), truths, speed, 360.0)
    return {"variant": rec.metadata["run"].get("variant"), "seed": int(rec.metadata["run"]["seed"]),
            "run_order": run_order, "oracle_order": lim.order, "first_agrees": bool(run_order) and run_order[0] == lim.order[0],
            "same_order": run_order == lim.order[: len(run_order)]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = []
    for p in sorted((args.folder / "runs").glob("*.mcap")):
        if not p.with_suffix(".json").exists():
            continue
        rows.append(orders(p))
        print(rows[-1], flush=True)
    for v in sorted({r["variant"] for r in rows}):
        rs = [r for r in rows if r["variant"] == v]
        print(f"{v}: first target as the oracle's in {sum(r['first_agrees'] for r in rs)} of {len(rs)}, "
              f"whole order (as far as the run got) in {sum(r['same_order'] for r in rs)}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
