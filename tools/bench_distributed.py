"""Benchmark the two-host rig in network namespaces: camera-to-command latency and field-off time after link loss.

    sudo .venv/bin/python tools/bench_distributed.py [--cuts 4] [--json out.json]

Runs the rig of ``TwoHostRig`` of tests/support/netns.py (simulator, blob detector and coil on host microscope;
ORRT*, shortest-path selection and SM control on host planner; mutual TLS over a veth cable), pulls the
cable ``--cuts`` times while the swarm is driven (the last outage outlasts the link lease, so the sessions
must reconnect), and reads the microscope's recording afterwards. Latency is taken over the closed-loop
tracking before the first cut; commands made from messages held up by an outage are reported apart. Targets (issue 8): camera-to-command
latency p50 < 5 ms and p99 < 20 ms excluding planning; field off within 500 ms of link loss.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarmbus.analysis.latency import latency_chain, percentiles_ms
from swarmbus.analysis.lineage import Lineage

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from support.netns import TwoHostRig, unavailable  # noqa: E402

from swarmbus.record.mcap_file import Recording, read_recording

TARGETS = ((850, 1000), (1500, 1600), (600, 1700), (1600, 500))


def hop_breakdown(rec: Recording, window: tuple[int, int]) -> dict[str, dict[str, float]]:
    """Per hop of the swarm chain (frame -> detector -> controller) within a window of frame times, in ms."""
    msgs = Lineage(rec).messages
    detect, control = [], []
    for c in latency_chain(rec):
        if len(c.chain) == 3 and c.planning_s == 0:
            f, d, k = (msgs[i].wall_ns for i in c.chain)
            if not window[0] <= f < window[1]:
                continue
            detect.append((d - f) * 1e-6)
            control.append((k - d) * 1e-6)
    out = {}
    for name, values in (("frame->swarm (decode + detect, host A)", detect),
                         ("swarm->command (link A->B + control, host B)", control)):
        if values:
            a = np.array(values)
            out[name] = {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99))}
    return out


def run(cuts: int, workdir: Path) -> dict[str, Any]:
    rig = TwoHostRig(workdir, watchdog_s=0.3, targets_um=TARGETS)
    trials: list[dict[str, float | None]] = []
    try:
        rig.start()
        if not rig.wait_log("microscope", "pre-flight passed", 60):
            raise SystemExit("the rig did not pass its pre-flight:\n" + rig.log("microscope")[-2000:])
        rig.start_watcher()
        # Steady state: from 2 s after the first command (the first messages through fresh routes and the
        # first calls of each node are warm-up, reported with all_commands_incl_outages) until the first cut.
        first = rig.wait_event(lambda e: e["topic"] == "command", 30, after_ns=0)
        steady = ((first["t"] if first else time.time_ns()) + int(2e9), 0)
        time.sleep(10.0)  # closed-loop tracking for the latency figures, before any cut
        steady = (steady[0], time.time_ns())
        for i in range(cuts):
            on = rig.wait_event(lambda e: e["topic"] == "coil" and e["msg"]["enabled"], 20, after_ns=time.time_ns())
            if on is None:
                break  # every target tracked: no field left to cut
            t_cut = time.time_ns()
            rig.pair.link_down()
            off = rig.wait_event(lambda e: e["topic"] == "coil" and "watchdog" in e["msg"]["reason"], 3, after_ns=t_cut)
            outage_s = 4.5 if i == cuts - 1 else 1.0
            time.sleep(max(0.0, outage_s - (time.time_ns() - t_cut) * 1e-9))
            t_up = time.time_ns()
            rig.pair.link_up()
            back = rig.wait_event(lambda e: e["topic"] == "coil" and e["msg"]["enabled"], 20, after_ns=t_up)
            trials.append({"outage_s": outage_s,
                           "field_off_ms": (off["msg"]["wall_ns"] - t_cut) * 1e-6 if off else None,
                           "resume_s": (back["t"] - t_up) * 1e-9 if back else None})
            time.sleep(2.0)
    finally:
        rig.close()
    rec = read_recording(workdir / "microscope.mcap")
    msgs = Lineage(rec).messages
    every = latency_chain(rec)
    lat = [c for c in every if steady[0] <= msgs[c.frame].wall_ns < steady[1]]
    offs = [t["field_off_ms"] for t in trials if t["field_off_ms"] is not None]
    return {"camera_to_command": percentiles_ms(lat, "to_command_s"),
            "camera_to_command_received": percentiles_ms(lat, "to_receipt_s"),
            "camera_to_coil": percentiles_ms(lat, "to_coil_s"),
            "hops": hop_breakdown(rec, steady),
            "all_commands_incl_outages": percentiles_ms(every, "to_command_s"),
            "link_loss": trials,
            "field_off_max_ms": max(offs) if offs else None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cuts", type=int, default=4, help="link cuts while the swarm is driven")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    ap.add_argument("--keep", type=Path, help="keep the rig's files (profile, logs, recording) in this folder")
    args = ap.parse_args(argv)
    if reason := unavailable():
        print(f"cannot run: {reason}", file=sys.stderr)
        return 2
    workdir = args.keep or Path(tempfile.mkdtemp(prefix="bench-distributed-"))
    result = run(args.cuts, workdir)
    lat = result["camera_to_command"]
    ok_lat = lat.get("n", 0) > 0 and lat["p50_ms"] < 5.0 and lat["p99_ms"] < 20.0
    ok_off = result["field_off_max_ms"] is not None and result["field_off_max_ms"] < 500.0
    print(json.dumps(result, indent=2))
    print(f"camera-to-command (planning excluded): n={lat.get('n', 0)} p50 {lat.get('p50_ms', float('nan')):.2f} ms, "
          f"p99 {lat.get('p99_ms', float('nan')):.2f} ms -> {'PASS' if ok_lat else 'MISS'} (p50 < 5, p99 < 20)")
    print(f"field off after link loss: max {result['field_off_max_ms']} ms over {len(result['link_loss'])} cuts -> "
          f"{'PASS' if ok_off else 'MISS'} (< 500 ms)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0 if ok_lat and ok_off else 1


if __name__ == "__main__":
    sys.exit(main())
