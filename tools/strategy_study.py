"""Tables and figures of the strategy study (docs/strategies.md) from a `swarmbus compare` output folder.

    nice -n 10 .venv/bin/python tools/strategy_study.py study --figures docs/figures [--recompute-oracle]

Per strategy: runs that tracked every target within the run's duration, the median time until all were
tracked with unfinished runs counted as later than any finished one (a censored median: "> 240 s" when
more than half did not finish), the same for the ratio to the oracle, and per seed the paired ratio to the
baseline (the first variant). ``--recompute-oracle`` computes the oracle metrics of every run again with
the installed oracle and stores them in the run's JSON, so a later ``swarmbus compare`` report shows them.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

LABELS = {"strategy-shortest": "shortest path (paper, eq. 6)", "strategy-intercept": "intercept",
          "strategy-tour": "tour"}


def load(folder: Path) -> list[dict[str, Any]]:
    return [json.loads(p.read_text()) for p in sorted((folder / "runs").glob("*.json"))]


def recompute_oracle(folder: Path, rows: list[dict[str, Any]], only_missing: bool = False) -> None:
    from swarmbus_plugins.oracle import oracle_metrics

    from swarmbus.record.mcap_file import read_recording

    for row in rows:
        path = folder / "runs" / f"{row['key']}.mcap"
        if not path.exists() or (only_missing and "oracle_own_speed_s" in row["metrics"]):
            continue
        rec = read_recording(str(path), topics={"truth"})
        for key, _label, value, _unit in oracle_metrics(rec, row["metrics"]):
            row["metrics"][key] = value
        (folder / "runs" / f"{row['key']}.json").write_text(json.dumps(row))


def censored_median(values: list[float]) -> float:
    """The median with unfinished runs as +inf."""
    return float(np.median(np.array(values, dtype=float))) if values else math.nan


def fmt(v: float, unit: str = "") -> str:
    return f"> {unit and 'duration'}" if math.isinf(v) else f"{v:.3g}{unit}"


def summarise(rows: list[dict[str, Any]]) -> tuple[dict[str, dict[str, Any]], list[str]]:
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    order = [v for v in LABELS if v in variants] + [v for v in variants if v not in LABELS]
    out: dict[str, dict[str, Any]] = {}
    by = {(r["variant"], r["seed"]): r for r in rows if r.get("exit_code", 1) == 0}
    for v in order:
        runs = sorted((r for (vv, _), r in by.items() if vv == v), key=lambda r: r["seed"])
        t = [r["metrics"].get("all_tracked_s") for r in runs]
        o = [r["metrics"].get("oracle_all_tracked_s") for r in runs]
        times = [x if x is not None else math.inf for x in t]
        ratios = [(x / b) if x is not None and b else math.inf for x, b in zip(t, o, strict=True)]
        own = [r["metrics"].get("oracle_own_speed_s") for r in runs]
        own_ratios = [(x / b) if x is not None and b else math.inf for x, b in zip(t, own, strict=True)]
        out[v] = {"runs": len(runs), "finished": sum(x is not None for x in t), "median_s": censored_median(times),
                  "median_ratio": censored_median(ratios), "median_own_ratio": censored_median(own_ratios),
                  "speed_um_s": float(np.nanmedian([r["metrics"].get("swarm_moving_speed_um_s") or math.nan
                                                    for r in runs])) if runs else math.nan,
                  "seeds": [r["seed"] for r in runs], "times": times,
                  "ratios": ratios, "oracle": [b if b is not None else math.nan for b in o],
                  "tracked": [r["metrics"].get("targets_tracked") for r in runs],
                  "select_p95_ms": [1e3 * (r["metrics"].get("select_time_p95_s") or math.nan) for r in runs]}
    base = order[0]
    for v in order[1:]:
        pairs = [(out[v]["times"][i], out[base]["times"][out[base]["seeds"].index(s)])
                 for i, s in enumerate(out[v]["seeds"]) if s in out[base]["seeds"]]
        both = [(a, b) for a, b in pairs if math.isfinite(a) and math.isfinite(b)]
        out[v]["paired_median_ratio"] = float(np.median([a / b for a, b in both])) if both else math.nan
        out[v]["faster"] = sum(1 for a, b in pairs if a < b)
        out[v]["pairs"] = len(pairs)
    return out, order


def table(summary: dict[str, dict[str, Any]], order: list[str], duration_s: float) -> str:
    lines = [f"| strategy | runs | all tracked within {duration_s:g} s | median time until all tracked | median ratio "
             "to the oracle | median ratio to the oracle at the swarm's own speed | swarm speed while moving, median "
             "| vs. shortest, paired: median ratio (both finished), runs faster |",
             "|---|---|---|---|---|---|---|---|"]
    for v in order:
        s = summary[v]
        med = f"> {duration_s:g} s" if math.isinf(s["median_s"]) else f"{s['median_s']:.1f} s"
        rat = f"> {duration_s / np.nanmedian(s['oracle']):.2f}" if math.isinf(s["median_ratio"]) else \
            f"{s['median_ratio']:.2f}"
        own = "> duration" if math.isinf(s["median_own_ratio"]) else f"{s['median_own_ratio']:.2f}"
        pair = "(baseline)" if v == order[0] else f"{s['paired_median_ratio']:.2f}, {s['faster']} of {s['pairs']}"
        lines.append(f"| {LABELS.get(v, v)} | {s['runs']} | {s['finished']} | {med} | {rat} | {own} | "
                     f"{s['speed_um_s']:.1f} um/s | {pair} |")
    return "\n".join(lines)


def figures(summary: dict[str, dict[str, Any]], order: list[str], duration_s: float, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    colors = {"strategy-shortest": "tab:grey", "strategy-intercept": "tab:blue", "strategy-tour": "tab:green"}
    paths = []
    # 1. Per seed: time until all were tracked, and the oracle.
    fig, ax = plt.subplots(figsize=(8, 3.6))
    seeds = sorted({s for v in order for s in summary[v]["seeds"]})
    for k, v in enumerate(order):
        s = summary[v]
        x = np.array([seeds.index(q) for q in s["seeds"]]) + (k - 1) * 0.22
        y = np.array([t if math.isfinite(t) else duration_s + 8 for t in s["times"]])
        fin = np.isfinite(s["times"])
        ax.scatter(x[fin], y[fin], color=colors.get(v), s=22, label=LABELS.get(v, v))
        ax.scatter(x[~fin], y[~fin], color=colors.get(v), marker="^", s=22)
    ref = order[0]
    ax.scatter(np.array([seeds.index(q) for q in summary[ref]["seeds"]]), summary[ref]["oracle"], color="k",
               marker="_", s=120, label="oracle (least possible)")
    ax.axhline(duration_s, color="k", lw=0.6, ls=":")
    ax.set_xticks(range(len(seeds)), [str(q) for q in seeds], fontsize=7)
    ax.set_xlabel("seed (triangles: not all tracked within the run)")
    ax.set_ylabel("time until all tracked (s)")
    ax.legend(fontsize=7, ncol=2, loc="lower right")
    fig.tight_layout()
    paths.append(out / "strategy-per-seed.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    # 2. Completion: fraction of runs with every target tracked by time t.
    fig, ax = plt.subplots(figsize=(5, 3.4))
    grid = np.linspace(0, duration_s, 481)
    for v in order:
        t = np.array(summary[v]["times"])
        ax.step(grid, [(t <= g).mean() for g in grid], where="post", color=colors.get(v), label=LABELS.get(v, v))
    o = np.array(summary[ref]["oracle"])
    ax.step(grid, [(o <= g).mean() for g in grid], where="post", color="k", ls="--", label="oracle")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("runs with all targets tracked")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(out / "strategy-completion.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    # 3. Ratio to the oracle.
    fig, ax = plt.subplots(figsize=(5, 3.4))
    for k, v in enumerate(order):
        r = np.array(summary[v]["ratios"])
        cap = np.where(np.isfinite(r), r, np.nan)
        ax.scatter(np.full(len(r), k) + np.linspace(-0.15, 0.15, len(r)), cap, color=colors.get(v), s=14)
        unfinished = int((~np.isfinite(r)).sum())
        if unfinished:
            ax.annotate(f"{unfinished} unfinished", (k, 1.02), ha="center", fontsize=7)
        if np.isfinite(summary[v]["median_ratio"]):
            ax.hlines(summary[v]["median_ratio"], k - 0.3, k + 0.3, color="k")
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_xticks(range(len(order)), [LABELS.get(v, v) for v in order], fontsize=7)
    ax.set_ylabel("time until all tracked / oracle's")
    fig.tight_layout()
    paths.append(out / "strategy-oracle-ratio.png")
    fig.savefig(paths[-1], dpi=130)
    plt.close(fig)
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path, help="the compare --out folder")
    ap.add_argument("--figures", type=Path, help="write the figures here")
    ap.add_argument("--duration", type=float, default=240.0, help="the runs' duration (s)")
    ap.add_argument("--recompute-oracle", action="store_true", help="compute the oracle metrics of every run again")
    ap.add_argument("--only-missing", action="store_true", help="with --recompute-oracle: only runs that lack "
                    "the current oracle's metrics")
    ap.add_argument("--json", type=Path, help="write the summary here")
    args = ap.parse_args()
    rows = load(args.folder)
    if args.recompute_oracle:
        recompute_oracle(args.folder, rows, args.only_missing)
    summary, order = summarise(rows)
    print(table(summary, order, args.duration))
    for v in order:
        s = summary[v]
        print(f"{v}: seeds {s['seeds']}\n  times {[round(t, 1) for t in s['times']]}\n  oracle "
              f"{[round(t, 1) for t in s['oracle']]}")
    if args.figures:
        for p in figures(summary, order, args.duration, args.figures):
            print("figure:", p)
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1, default=str))


if __name__ == "__main__":
    main()
