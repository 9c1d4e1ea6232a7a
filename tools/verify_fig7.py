"""Verify the Fig. 7 pair with real runs: ``swarmbus up`` each profile over seeds, errors from the recordings.

For every profile and seed it writes a temporary profile that extends the given one with ``seed = N`` (and,
unless ``--keep-frames``, ``camera_fps = 0``: the truth detector does not read frames, so the run is the same
without them), runs ``swarmbus up PROFILE --record RUN.mcap``, reads the recording back
(:func:`swarmbus.recording.read_recording`) and measures the distance error of every recorded ``truth``
position to the latest ``path``. It prints per-seed and pooled figures and the SM/PID ratios of issue 5.

    .venv/bin/python tools/verify_fig7.py profiles/ab/circle-sm.toml profiles/ab/circle-pid.toml --seeds 10
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from swarmbus.analysis.metrics import compute_metrics
from swarmbus.record.mcap_file import read_recording
from swarmbus.runtime.bus import free_port


def errors_of(mcap: Path) -> np.ndarray:
    """Distance (um) of each recorded true swarm position to the latest path: the metrics' distance error."""
    m = compute_metrics(read_recording(mcap, topics={"truth", "path"}))
    if "error_um" not in m.series:
        raise SystemExit(f"{mcap}: no distance error: {'; '.join(m.problems)}")
    return m.series["error_um"][1]


def run_one(profile: Path, seed: int, out_dir: Path, duration_s: float, keep_frames: bool) -> dict[str, float]:
    """One ``swarmbus up`` run of ``profile`` with ``seed``; its error figures."""
    with tempfile.NamedTemporaryFile("w", suffix=".toml", dir=profile.parent, prefix=".seed-", delete=False) as f:
        f.write(f'extends = "{profile.name}"\nseed = {seed}\n')
        if not keep_frames:
            f.write("\n[nodes.sim.params]\ncamera_fps = 0.0\n")
        tmp = Path(f.name)
    mcap = out_dir / f"{profile.stem}-seed{seed}.mcap"
    try:
        done = subprocess.run([str(Path(sys.executable).parent / "swarmbus"), "up", str(tmp), "--duration",
                               str(duration_s), "--record", str(mcap), "--port", str(free_port())],
                              capture_output=True, text=True)
        if done.returncode:
            raise SystemExit(f"swarmbus up {profile.name} with seed {seed} failed:\n{done.stdout}{done.stderr}")
    finally:
        tmp.unlink(missing_ok=True)
    err = errors_of(mcap)
    return {"seed": seed, "mean_um": float(err.mean()), "max_um": float(err.max()), "samples": int(len(err))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("profiles", type=Path, nargs="+", help="the SM profile first, then the PID profile")
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..N")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--duration", type=float, default=150.0, help="simulated seconds per run at most")
    ap.add_argument("--out", type=Path, default=Path("fig7-runs"), help="folder for the recordings")
    ap.add_argument("--keep-frames", action="store_true", help="render and record the camera frames too")
    ap.add_argument("--json", type=Path, help="write the per-run figures here")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    table: dict[str, list[dict[str, float]]] = {}
    for profile in args.profiles:
        rows = table[profile.stem] = []
        for seed in seeds:
            rows.append(run_one(profile.resolve(), seed, args.out, args.duration, args.keep_frames))
            r = rows[-1]
            print(f"{profile.stem:>12} seed {seed:3d}: mean {r['mean_um']:6.2f} um, max {r['max_um']:6.2f} um "
                  f"({r['samples']} samples)", flush=True)
    summary = {}
    for name, rows in table.items():
        means, maxes = [r["mean_um"] for r in rows], [r["max_um"] for r in rows]
        summary[name] = {"mean_um": float(np.mean(means)), "max_um": float(np.max(maxes)),
                         "mean_of_max_um": float(np.mean(maxes))}
        s = summary[name]
        print(f"{name:>12}: mean error {s['mean_um']:.2f} um (mean over seeds), max {s['max_um']:.2f} um "
              f"(over all seeds), mean of per-seed max {s['mean_of_max_um']:.2f} um")
    if len(summary) == 2:
        (a, sa), (b, sb) = summary.items()
        print(f"{a}/{b}: mean ratio {sa['mean_um'] / sb['mean_um']:.2f} (target <= 0.5), max ratio "
              f"{sa['max_um'] / sb['max_um']:.2f} (target <= 0.35), mean-of-max ratio "
              f"{sa['mean_of_max_um'] / sb['mean_of_max_um']:.2f}")
    if args.json:
        args.json.write_text(json.dumps({"runs": table, "summary": summary}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
