"""Benchmarks of `swarmbus fit`: fit time, parameter recovery on random plants, and the predictive check.

    .venv/bin/python tools/bench_fit.py [--minutes 5] [--fresh 5]        # fit time (target < 60 s)
    .venv/bin/python tools/bench_fit.py --recovery 20 [--dev] [--skip K] # parameter recovery
    .venv/bin/python tools/bench_fit.py --corner 10 [--skip K]           # the same where turns are noisy
    .venv/bin/python tools/bench_fit.py --beyond 10 [--skip K]           # the same beyond the ranges
    .venv/bin/python tools/bench_fit.py --pipeline 10 [--skip K]         # the same through swarmbus up
    .venv/bin/python tools/bench_fit.py --predictive 6 [--dev] [--skip K]  # the twin's closed-loop error
    .venv/bin/python tools/bench_fit.py --paper-variants 8 [--dev]       # the same on paper-rig variants
    .venv/bin/python tools/bench_fit.py --seen 16 [--skip K]             # recovery on rendered paper rigs
    .venv/bin/python tools/bench_fit.py --recovery 1 --dev-only          # development seeds only
    .venv/bin/python tools/bench_fit.py --floors                         # the model-error floors

Plants are drawn uniformly within tests/support/plants.RANGES with fixed seeds, each mode's fresh seeds
(never used to develop the fit) reported apart from its development seeds (``--dev`` runs those too).

Fit time: one hand-made plant (the paper rig's heading, speed and latency) and ``--fresh`` plants (seeds
3000..). Each recording is written to a real MCAP file (command and swarm topics only, as a coil rig records)
and timed through the command's own path: reading the MCAP into arrays (swarmbus.cli.fit.recorded_arrays)
and the simulator's fitter. Prints wall and CPU time per case and the held-out prediction error.

``--recovery N``: N fresh plants (seeds 6000 + K.. with ``--skip K``; development seeds 1000-1019), each
recorded under the excite law for as long as profiles/rig/identify.toml records (300 s; ``--recovery-s 150``
for the shorter case the fit was developed on; ``--fps`` for another camera rate than the paper's 10 frames/s)
and fitted; prints the per-quantity table of tests/support/plants.TOLERANCES (worst
case, plants within) and exits 1 if any quantity misses its tolerance on any plant.

``--beyond N``: recovery on N plants (seeds 12000 + K..) drawn as the others are but from ranges widened by half
their width on both sides (within tests/support/plants.PHYSICAL): the fit on swarms beyond those it was
developed and documented for, with the same tolerances.

``--corner N``: recovery on the N plants after the first K (``--skip K``), from seed 8000 on, that fall where
the heading noise is at least 0.6 of the turn cap (in sqrt(s)), drawn as the others are: about 4 % of plants,
among them the recovery's latency misses. Each plant's line, and the summary, say which the fit noted as
having noisy turns (identify.noisy_turn_notes), and how the un-noted plants did.

``--pipeline N``: recovery on N fresh plants (seeds 10000 + K..) recorded as a lab records them: each plant's
identification profile (profiles/rig/identify.toml's clock, arena and excitation; the simulator node with the
plant; the truth detector with its jitter) run by ``swarmbus up`` (the nodes over Zenoh, the recorder writing
MCAP), and the recording fitted through the fit command's path; the same tolerances. The mean mobility the speed
scale is checked against is the simulator node's seeded mobility process, drawn again (the commands do not move
it). About a minute per plant.

``--predictive N``: N fresh plants (seeds 5000 + K.. with ``--skip K``; development seeds 2000-2003). Each plant's 5-minute
identification recording (the excite law, as profiles/rig/identify.toml runs it) is fitted; then the SM
controller (gains/sm.toml) follows the Fig. 7 circle on ``--seeds`` seeds x 80 s on the plant and on its twin
(the in-process loop, seed k of the plant and seed k of the twin drawing the same unit random numbers: common
random numbers, the twin seeing none of the plant's parameters), and the distance errors' mean and 95th
percentile are compared (target: within 20 %). With ``--noise-floor`` plant and twin are also run on a second,
disjoint set of seeds: how far the plant lands from itself is the statistic's own noise, and the twin against
the plant there is the check replicated (a miss on one seed set alone is within that noise).

``--paper-variants N``: the predictive check on N variants of the paper rig (tools/paper_rig_variant.py, seeds
300 + K..; development seeds 200-203), each with the rig's whole structure (mobility map and ceiling, slip,
flows, alignment loss), detected at its reference point and fitted on the nominal rig as its base. Beside the
twin it prints the twin that took the fitted mobility as it was (the map and ceiling counted twice), and the
speed scale (v_max times the whole mobility factor's mean): the plant's over the long run, its identification
recording's (the factor's mean over the fitted part: the day and the arena's patches the swarm saw, which a
twin can know no better) beside the fitted one with its error, and the twins' over the long run.

The recovery and predictive modes end with the printed standard errors' calibration over their fits: per parameter the median
|fit - truth| / error (a normal's 0.67) and the share beyond 2 errors (0.05), for the printed errors and for
the noise's share alone (the printed error without the model error's floor, identify.MODEL_ERROR_FLOOR,
HEADING_NOISE_SHARE and NOISY_TURN_SHARE).

``--seen N``: recovery where the detections come from the camera, as on a lab's rig: the paper rig as shipped
(hand-made) and N fresh variants of it (tools/paper_rig_variant.py, seeds 600 + K..; every plant value within
+-30 %), each run as profiles/rig/identify.toml runs it (tests/support/rendered.py: the simulator's physics
and camera, the blob detector and the excite controller in one process, message for message the run `swarmbus
up` records) and fitted on its own profile as `swarmbus fit` fits it (the diffusion corrected by the bias its
twin's replay shows, plugins/simulator/seen_bias.py), so the structure taken as known is the plant's. The
tolerances are tests/support/plants.SEEN_TOLERANCES: the detection jitter is the frames' own, not checked; the
slip and the end exchange are; the speed scale against the one the recording saw, and the mobility as the twin's
time std. About a minute per plant on an idle machine.
``--floors``: the model-error floors of identify.MODEL_ERROR_FLOOR measured again on the development plants
alone (1000-1019 at 150 s, 2000-2003 and 7000-7007 at 5 minutes): per length and parameter the printed
errors' median |z| and share beyond 2, and the smallest floor that brings the median to 0.67, beside the
floor in use.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.optimize import brentq

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from paper_rig_variant import variant  # noqa: E402
from support.plants import (  # noqa: E402
    SEEN_TOLERANCES,
    TOLERANCES,
    Check,
    Plant,
    busy_detector,
    checked,
    draw_plant,
    error_stats,
    excite,
    glitching_detector,
    twin_plant,
    write_mcap,
)
from support.rendered import identify_rendered  # noqa: E402
from swarmbus_plugins.simulator.fitter import fit_on_base, fit_simulator  # noqa: E402
from swarmbus_plugins.simulator.identify import (  # noqa: E402
    MODEL_ERROR_FLOOR,
    FitOptions,
    FitResult,
    fit,
    model_error_floor,
    noisy_turn_notes,
)
from swarmbus_plugins.simulator.node import Simulator, simulation_setup, swarm_model  # noqa: E402
from swarmbus_plugins.simulator.physics import Simulation, SwarmModel  # noqa: E402
from swarmbus_plugins.simulator.twin import (  # noqa: E402
    simulator_params,
    twin_mobility,
    twin_mobility_stderr,
    whole_mobility_law,
)

from swarmbus.cli.fit import recorded_arrays, toml_value  # noqa: E402
from swarmbus.config.profile import load_profile  # noqa: E402
from swarmbus.contract.hookspecs import FittedPlant  # noqa: E402
from swarmbus.contract.params import build_params  # noqa: E402

# the recordings detect the reference point with white jitter, as the truth detector does
BASE_NODES = {"sim": {"plugin": "simulator", "params": {"gamma_m_rad": 1.0}}, "detector": {"plugin": "truth"}}
RECOVERY_FRESH, RECOVERY_DEV = 6000, range(1000, 1020)
PREDICTIVE_FRESH, PREDICTIVE_DEV = 5000, range(2000, 2004)
VARIANTS_FRESH, VARIANTS_DEV = 300, range(200, 204)
#: --corner: plants from this seed on whose heading noise is at least this share of their turn cap (sqrt(s))
CORNER_FROM, CORNER_RATIO = 8000, 0.6
#: --pipeline: its fresh seeds
PIPELINE_FRESH = 10000
#: --seen: its fresh paper-rig variants (tools/paper_rig_variant.py seeds; 101-116, 200-203 and 300-385 are
#: the twin's and the paper variants' benches')
SEEN_FRESH = 600
#: --beyond: its fresh seeds, and how far each documented range is widened on both sides (of its width)
BEYOND_FRESH, BEYOND_WIDEN = 12000, 0.5
PAPER = Path(__file__).resolve().parents[1] / "profiles" / "rig" / "paper.toml"
IDENTIFY = PAPER.with_name("identify.toml")
#: The length (s) of the recording the identification profile makes: what a lab fits, so recovery's default.
IDENTIFY_S = float(tomllib.loads(IDENTIFY.read_text())["nodes"]["excite"]["params"]["duration_s"])


def paper_plant() -> Plant:
    """The hand-made case: the paper rig's plant as far as the fit's model goes."""
    return Plant(replace(SwarmModel(), v_max_um_s=50.0, tau_heading_s=0.3, max_turn_rate_rad_s=0.45,
                         tau_speed_s=0.6, motion_bias_rad=0.06, noise_um_sqrt_s=4.0, heading_noise_rad_sqrt_s=0.1,
                         mobility_std=0.1), 0.15, 3.0)


def one(name: str, plant: Plant, seed: int, minutes: float, folder: Path) -> tuple[float, float]:
    rec = excite(plant, seed, minutes * 60.0)
    run = folder / f"{name}.mcap"
    write_mcap(rec, run)
    w0, c0 = time.perf_counter(), time.process_time()
    commands, swarm = recorded_arrays(run)
    fitted = fit_simulator(commands, swarm, BASE_NODES, {})
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    p = fitted.prediction
    print(f"{name:>12}: {len(swarm['t_s'])} detections, fit {wall:5.1f} s wall ({cpu:5.1f} s CPU); held-out RMS "
          f"{p['one_step_rms_um']:.2f} um one step, {p['horizon_rms_um']:.2f} um over {p['horizon_s']:g} s",
          flush=True)
    return wall, cpu


def fit_time(minutes: float, n_fresh: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        print("hand-made:")
        hand = [one("paper-rig", paper_plant(), 1, minutes, folder)]
        fresh = []
        if n_fresh:
            print(f"fresh (seeds 3000..{3000 + n_fresh - 1}):")
            fresh = [one(f"plant-{s}", draw_plant(s), s, minutes, folder) for s in range(3000, 3000 + n_fresh)]
    for label, rows in (("hand-made", hand), ("fresh", fresh)):
        if not rows:
            continue
        walls, cpus = np.array([w for w, _ in rows]), np.array([c for _, c in rows])
        print(f"{label}: fit time of a {minutes:g}-minute recording: median {np.median(walls):.1f} s, max "
              f"{walls.max():.1f} s wall; median {np.median(cpus):.1f} s, max {cpus.max():.1f} s CPU (target < 60 s; "
              f"the wall time counts only on an otherwise idle machine)")


def calibration_table(label: str, fits: list[tuple[dict[str, float], FitResult]]) -> None:
    """How well the printed standard errors cover the truth: per parameter, the median of |z| = |fit - truth| /
    error (a normal's: 0.67) and the share of |z| > 2 (0.05), for the printed errors and for the noise's share
    alone (without the model error's floor: identify.MODEL_ERROR_FLOOR, HEADING_NOISE_SHARE and
    NOISY_TURN_SHARE). v_max against the long-run v_max, as the twin uses it."""
    print(f"  {label}: median |z| (a normal: 0.67) / share |z| > 2 (0.05), {len(fits)} fits")
    print(f"    {'parameter':<22} {'printed errors':>14}   {'noise share alone':>17}")
    for name in fits[0][1].stderr:
        if not all(np.isfinite(truth.get(name, np.nan)) for truth, _ in fits):
            continue  # not a plant value (a rendered rig's detection jitter is its frames')
        err = np.array([abs(r.values[name] - truth[name]) for truth, r in fits])
        se = np.array([max(r.stderr[name], 1e-12) for _, r in fits])
        floor = np.array([model_error_floor(name, r.values) for _, r in fits])
        noise = np.sqrt(np.maximum(se ** 2 - floor ** 2, 1e-24))
        z, zn = err / se, err / noise
        print(f"    {name:<22} {np.median(z):5.2f} / {np.mean(z > 2):4.2f}      {np.median(zn):5.2f} / {np.mean(zn > 2):4.2f}")


def floor_calibration(name: str, fits: list[tuple[dict[str, float], FitResult]]) -> tuple[float, float, float]:
    """For ``name`` over ``fits``: the median |fit - truth| / printed error and the share beyond 2 errors, and
    the smallest model-error floor (in MODEL_ERROR_FLOOR's unit: a fraction of the value or the parameter's own)
    that brings that median to a normal's 0.67, the error being the noise's share, the heading noise's share
    and the floor in quadrature."""
    floor, relative = MODEL_ERROR_FLOOR[name]
    e = np.array([abs(r.values[name] - truth[name]) for truth, r in fits])
    se = np.array([max(r.stderr[name], 1e-12) for _, r in fits])
    u = np.array([abs(r.values[name]) if relative else 1.0 for _, r in fits])
    rest2 = np.maximum(se ** 2 - (floor * u) ** 2, 0.0)  # the noise's and the heading noise's shares
    zs = e / se

    def median(f: float) -> float:
        return float(np.median(e / np.sqrt(np.maximum(rest2 + (f * u) ** 2, 1e-24))))

    if median(0.0) <= 0.67:
        need = 0.0
    else:
        hi = 1.0
        while median(hi) > 0.67 and hi < 1e3:
            hi *= 2.0
        need = float(brentq(lambda f: median(f) - 0.67, 0.0, hi, xtol=1e-6))
    return float(np.median(zs)), float(np.mean(zs > 2)), need


def floors_table() -> None:
    """The model-error floors measured on the development plants: per recording length (1000-1019 at 150 s;
    2000-2003 and 7000-7007 at 5 minutes) and parameter, the printed errors' median |z| and share beyond 2, and
    the smallest floor that brings the median to 0.67 (:func:`floor_calibration`); identify.MODEL_ERROR_FLOOR
    takes the larger of the two lengths'. Fresh seeds are not used."""
    sets = {"150 s": (list(RECOVERY_DEV), 150.0), "5 min": ([*PREDICTIVE_DEV, *range(7000, 7008)], 300.0)}
    found: dict[str, list[tuple[dict[str, float], FitResult]]] = {}
    for label, (seeds, duration) in sets.items():
        print(f"floors: {label}, development plants {seeds[0]}-{seeds[-1]}", flush=True)
        fits = []
        for seed in seeds:
            plant = draw_plant(seed)
            rec = excite(plant, seed, duration)
            fits.append((plant.truth(), fit(rec.commands, rec.detections)))
            print(f"  plant {seed} fitted", flush=True)
        found[label] = fits
    print(f"  {'parameter':<36} {'floor':>7}   " + "   ".join(f"{label + ': median |z| / >2, floor for 0.67':>38}"
                                                     for label in sets))
    for name, (floor, relative) in MODEL_ERROR_FLOOR.items():
        if name not in found["150 s"][0][0]:
            continue
        cells = [floor_calibration(name, fits) for fits in found.values()]
        label = name + (" (relative)" if relative else "")
        print(f"  {label:<36} {floor:7.4g}   " + "   ".join(f"{m:27.2f} / {b:4.2f}, {f:7.4g}" for m, b, f in cells))


def corner_seeds(n: int, skip: int) -> list[int]:
    """The plants after the first ``skip``, from seed CORNER_FROM on, whose heading noise is at least
    CORNER_RATIO of their turn cap: ``n`` of them."""
    found: list[int] = []
    seed = CORNER_FROM
    while len(found) < skip + n:
        model = draw_plant(seed).model
        if model.heading_noise_rad_sqrt_s >= CORNER_RATIO * model.max_turn_rate_rad_s:
            found.append(seed)
        seed += 1
    return found[skip:]


class Fitted(NamedTuple):
    """One recovery case: the plant, its fit, the whole mobility factor's mean over the fitted part of its
    recording, and the fit's CPU time (s)."""

    plant: Plant
    result: FitResult | FittedPlant
    mean_mobility: float
    cpu_s: float


def fitted_in_process(recording_s: float, fps: float = 10.0, dropped: float = 0.0, stamp_s: float = 0.0,
                      glitch: float = 0.0, widen: float = 0.0) -> Callable[[int], Fitted]:
    """Recovery's cases as tests/support/plants.excite records them: the plant driven in-process, detected
    (and commanded) at ``fps``; with ``dropped`` or ``stamp_s``, as a busy detector records them, and with
    ``glitch``, a detector taking something else for the swarm (tests/support/plants.busy_detector,
    glitching_detector); with ``widen``, the plant drawn beyond the documented ranges (draw_plant's)."""
    def one_fit(seed: int) -> Fitted:
        plant = draw_plant(seed, widen)
        rec = excite(plant, seed, recording_s, fps=fps)
        if glitch:  # drawn apart from the dropped frames (with one seed, the same draws chose both)
            rec = glitching_detector(rec, glitch, [seed, 2])
        if dropped or stamp_s:
            rec = busy_detector(rec, dropped, stamp_s, seed)
        c0 = time.process_time()
        result = fit(rec.commands, rec.detections)
        return Fitted(plant, result, rec.fitted_mobility(), time.process_time() - c0)
    return one_fit


def identification_profile(plant: Plant, seed: int, fps: float = 10.0) -> str:
    """The identification run on ``plant`` as a lab would start it, as a profile: profiles/rig/identify.toml's
    clock, arena and excitation, the simulator node with the plant (the fit's model: every other effect at the
    simulator's default) and the truth detector with the plant's jitter and 0.03 rad on the axis, as
    tests/support/plants.excite detects; the camera, the simulator's ticks and the clock's step at ``fps``."""
    ident = tomllib.loads(IDENTIFY.read_text())
    t = plant.truth()
    sim = {k: v for k, v in t.items() if k not in ("detection_jitter_um", "drift_x_um_s", "drift_y_um_s")}
    shown = {k: ident["nodes"]["sim"]["params"][k] for k in ("start_um", "n_targets", "stop_when_done")}
    sim.update(drift_um_s=[t["drift_x_um_s"], t["drift_y_um_s"]], gamma_m_rad=plant.model.gamma_m_rad,
               mobility_tau_s=plant.model.mobility_tau_s, camera_fps=fps, **shown)
    tables = {"clock": {**ident["clock"], "step_s": 1.0 / fps}, "world": ident["world"],
              "nodes.sim": {"plugin": "simulator", "rate_hz": fps}, "nodes.sim.params": sim,
              "nodes.detector": {"plugin": "truth"},
              "nodes.detector.params": {"noise_um": t["detection_jitter_um"], "heading_noise_rad": 0.03},
              "nodes.excite": {"plugin": "excite"}, "nodes.excite.params": ident["nodes"]["excite"]["params"]}
    lines = [f'description = "the identification run on random plant {seed} (tools/bench_fit.py --pipeline)"',
             'rig = "sim"', f"seed = {seed}"]
    for name, table in tables.items():
        lines += ["", f"[{name}]"] + [f"{k} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def recorded_mobility(profile: Path, t_s: np.ndarray) -> float:
    """The whole mobility factor's mean at stamps ``t_s`` (s from the run's start) in the run of ``profile``'s
    simulator node: its seeded mobility process, which the commands do not move, drawn again."""
    prof = load_profile(profile)
    p = build_params(Simulator, prof.data["nodes"]["sim"]["params"], where=str(profile))
    sim = Simulation(prof.world(), swarm_model(p), simulation_setup(p), seed=prof.seed)
    factors = []
    for t in t_s:
        sim.advance(int(round(t * 1e9)))
        factors.append(sim.mobility_factor())
    return float(np.mean(factors))


def fitted_through_the_pipeline(folder: Path, fps: float = 10.0) -> Callable[[int], Fitted]:
    """Recovery's cases through the rig's own pipeline: ``swarmbus up`` runs the plant's identification profile
    (:func:`identification_profile`; nodes over Zenoh, recorded to MCAP), and the recording is fitted through
    the fit command's path (its arrays read from the MCAP file, the simulator's fitter, the random plants'
    base)."""
    def one_fit(seed: int) -> Fitted:
        plant = draw_plant(seed)
        profile, run = folder / f"identify-{seed}.toml", folder / f"identify-{seed}.mcap"
        profile.write_text(identification_profile(plant, seed, fps))
        done = subprocess.run([str(Path(sys.executable).with_name("swarmbus")), "up", str(profile), "--record",
                               str(run)], capture_output=True, text=True, check=False)
        if done.returncode:
            raise SystemExit(f"swarmbus up {profile} failed:\n{done.stdout}{done.stderr}")
        commands, swarm = recorded_arrays(run)
        c0 = time.process_time()
        result = fit_simulator(commands, swarm, BASE_NODES, {})
        cpu = time.process_time() - c0
        t = swarm["t_s"] - swarm["t_s"][0]
        return Fitted(plant, result, recorded_mobility(profile, t[: int((1.0 - FitOptions.holdout) * len(t))]), cpu)
    return one_fit


def seen_profile(folder: Path, seed: int | None, sets: dict[str, float] | None = None) -> Path:
    """profiles/rig/identify.toml with the paper rig's variant ``seed`` (tools/paper_rig_variant.py, every value
    within +-30 %) and ``sets`` (plant fields) as a layer, or as it is (None)."""
    if seed is None:
        return IDENTIFY
    path = folder / f"identify-variant-{seed}.toml"
    path.write_text(f'extends = "{IDENTIFY}"\n\n[nodes.sim.params]\n'
                    + "".join(f"{k} = {toml_value(v)}\n" for k, v in {**variant(seed, 0.3), **(sets or {})}.items()))
    return path


def fitted_seen(folder: Path) -> Callable[[int | None], Fitted]:
    """Recovery's cases on a rendered rig (tests/support/rendered.identify_rendered: the identification profile's
    simulator, camera, blob detector and excitation in one process), each fitted on its own profile as the base
    as `swarmbus fit` fits it (fitter.fit_on_base: the diffusion corrected by its twin's bias), so the structure
    taken as known is the plant's. The speed scale is checked against the one the recording
    saw (SeenPlant.day), and the mobility as the twin takes it: its time std (twin.twin_mobility), of which the
    map and the ceiling make the rest of the fitted spread."""
    def one_fit(seed: int | None) -> Fitted:
        profile = seen_profile(folder, seed)
        plant, rec, _ = identify_rendered(profile, seed)
        c0 = time.process_time()
        r = fit_on_base(rec.commands, rec.detections, load_profile(profile).data["nodes"], {})[0]
        cpu = time.process_time() - c0
        model = plant.model
        as_twin = replace(r, values={**r.values, "mobility_std": twin_mobility(r.values["mobility_std"], model,
                                                                               r.track)[0]},
                          stderr={**r.stderr, "mobility_std": twin_mobility_stderr(r, model)["mobility_std"]})
        return Fitted(replace(plant, day=rec.fitted_mobility()), as_twin, 1.0, cpu)
    return one_fit


def _plant_name(seed: int | None) -> str:
    return "as shipped" if seed is None else str(seed)


def recovery_table(label: str, seeds: Sequence[int | None], one_fit: Callable[[int], Fitted], recorded: str,
                   tolerances: dict[str, Check] = TOLERANCES) -> bool:
    """Fit every plant (``one_fit``), print the per-quantity table of ``tolerances``; True when every quantity is
    within on every plant. ``recorded`` says how the recordings were made."""
    shown = f"{seeds.start}-{seeds.stop - 1}" if isinstance(seeds, range) else ", ".join(map(_plant_name, seeds))
    print(f"{label}: seeds {shown}, {recorded}", flush=True)
    rows: dict[str, list[tuple[float, float, int]]] = {name: [] for name in tolerances}
    fits, noted = [], []
    for seed in seeds:
        case = one_fit(seed)
        result = case.result
        fits.append((case.plant.truth(), result))
        misses = []
        for name, (err, limit) in checked(case.plant, result.values, result.stderr, case.mean_mobility,
                                          tolerances).items():
            rows[name].append((err, limit, seed))
            if not err <= limit:
                misses.append(name)
        if noisy_turn_notes(result.values):
            noted.append(seed)
        print(f"  plant {_plant_name(seed)}: fit {case.cpu_s:.1f} s CPU; "
              + ("all within" if not misses else "MISSED " + ", ".join(misses))
              + ("; noted: noisy turns" if seed in noted else ""), flush=True)
    print(f"  {'quantity (tolerance)':<36} {'within':>8} {'worst error / limit (plant)':>30}")
    ok = True
    for name, vals in rows.items():
        within = sum(err <= limit for err, limit, _ in vals)
        err, limit, seed = max(vals, key=lambda v: v[0] / v[1])
        ok &= within == len(vals)
        print(f"  {name:<36} {within:>3}/{len(vals):<4} {err:>10.3g} / {limit:<8.3g} ({_plant_name(seed)})")
    plant_within = [all(vals[i][0] <= vals[i][1] for vals in rows.values()) for i in range(len(seeds))]
    plants_ok = sum(plant_within)
    calibration_table(label, fits)
    if noted:
        rest = [ok for seed, ok in zip(seeds, plant_within, strict=True) if seed not in noted]
        print(f"{label}: the fit noted noisy turns on {', '.join(map(str, noted))}; every quantity within on "
              f"{sum(rest)} of the {len(rest)} other plants", flush=True)
    print(f"{label}: {'PASS' if ok else 'FAIL'}: every quantity within its tolerance on {plants_ok} of {len(seeds)} "
          f"plants", flush=True)
    return ok


def predictive_table(label: str, seeds: range, n_seeds: int, minutes: float, noise_floor: bool = False) -> int:
    """The twin's distance error against the plant's under the same controller; returns how many are within."""
    runs, other = range(1, 1 + n_seeds), range(101, 101 + n_seeds)
    print(f"{label}: seeds {seeds.start}-{seeds.stop - 1}; {minutes:g}-minute identification recordings; SM on the "
          f"Fig. 7 circle, {n_seeds} seeds x 80 s (target: twin within 20 % on mean and p95)", flush=True)
    print(f"  {'plant':>5} {'mean: plant -> twin':>26} {'p95: plant -> twin':>28}  both  "
          + (f"{'other seeds: plant itself; twin':>38}  " if noise_floor else "")
          + "latency, diffusion, mobility std: fit/true")
    within, fits = 0, []
    for seed in seeds:
        plant = draw_plant(seed)
        rec = excite(plant, seed, minutes * 60.0)
        r = fit(rec.commands, rec.detections)
        fits.append((plant.truth(), r))
        twin = twin_plant(r.values, simulator_params(r, plant.model), plant)
        (rm, rp), (tm, tp) = error_stats(plant, runs), error_stats(twin, runs)
        floor = ""
        if noise_floor:
            (am, ap), (bm, bp) = error_stats(plant, other), error_stats(twin, other)
            floor = f"{am / rm - 1:+4.0%} / {ap / rp - 1:+4.0%};  {bm / am - 1:+4.0%} / {bp / ap - 1:+4.0%}" + " " * 10
        ok = abs(tm / rm - 1) <= 0.2 and abs(tp / rp - 1) <= 0.2
        within += ok
        t = plant.truth()
        print(f"  {seed:>5} {rm:7.2f} -> {tm:5.2f} um ({tm / rm - 1:+4.0%}) {rp:8.2f} -> {tp:5.2f} um "
              f"({tp / rp - 1:+4.0%})  {'yes' if ok else 'no ':>4}  {floor}"
              f"{r.values['command_latency_s']:.2f}/{t['command_latency_s']:.2f} s, "
              f"{r.values['noise_um_sqrt_s']:.2f}/{t['noise_um_sqrt_s']:.2f} um/sqrt(s), "
              f"{r.values['mobility_std']:.3f}/{t['mobility_std']:.3f}", flush=True)
    calibration_table(label, fits)
    print(f"{label}: {within} of {len(seeds)} plants within 20 % on both", flush=True)
    return within


def paper_rig_plant(seed: int | None) -> Plant:
    """The paper rig's plant (profiles/rig/paper.toml, its whole structure: mobility map and ceiling, slip,
    flows, alignment loss) or, with a seed, its variant (tools/paper_rig_variant.py, every value within
    +-30 %); detected at its reference point with 2 um of jitter."""
    params = {**tomllib.loads(PAPER.read_text())["nodes"]["sim"]["params"],
              **(variant(seed, 0.3) if seed is not None else {})}
    p = build_params(Simulator, params, where=str(PAPER))
    return Plant(swarm_model(p), p.command_latency_s, 2.0)


def paper_variant_table(label: str, seeds: range, n_seeds: int, minutes: float) -> int:
    """The predictive check on paper-rig variants, each fitted on the nominal paper rig as its base (the lab's
    guess of the structure), with the twin's mobility mapped through the base's map and ceiling (twin.py) and,
    for comparison, as fitted (the map and ceiling counted twice); returns how many mapped twins are within."""
    runs = range(1, 1 + n_seeds)
    base = paper_rig_plant(None)
    print(f"{label}: variants {seeds.start}-{seeds.stop - 1} of the paper rig, base the nominal rig; "
          f"{minutes:g}-minute identification recordings; SM on the Fig. 7 circle, {n_seeds} seeds x 80 s (target: "
          f"twin within 20 % on mean and p95)", flush=True)
    print(f"  {'plant':>5} {'mean: plant -> twin (as fitted)':>38} {'p95: plant -> twin (as fitted)':>40}  both  "
          f"speed scale: plant's long run, its recording's -> fit; twin's long run (as fitted); heading noise, slip: "
          f"plant -> fit")
    within = 0
    for seed in seeds:
        plant = paper_rig_plant(seed)
        rec = excite(plant, seed, minutes * 60.0)
        r = fit(rec.commands, rec.detections, FitOptions(base=base.model))
        mapped = twin_plant(r.values, simulator_params(r, base.model), base)
        as_fitted = twin_plant(r.values, simulator_params(r, replace(base.model, mobility_patch_std=0.0,
                                                                     mobility_ceiling=0.0)), base)
        (rm, rp), (tm, tp), (fm, fp) = (error_stats(x, runs) for x in (plant, mapped, as_fitted))
        ok = abs(tm / rm - 1) <= 0.2 and abs(tp / rp - 1) <= 0.2
        within += ok
        scale = [x.model.v_max_um_s * whole_mobility_law(x.model.mobility_std, x.model)[0]
                 for x in (plant, mapped, as_fitted)]
        recorded = plant.model.v_max_um_s * rec.fitted_mobility()
        print(f"  {seed:>5} {rm:7.2f} -> {tm:5.2f} ({tm / rm - 1:+4.0%}; {fm / rm - 1:+4.0%}) um "
              f"{rp:8.2f} -> {tp:5.2f} ({tp / rp - 1:+4.0%}; {fp / rp - 1:+4.0%}) um  {'yes' if ok else 'no ':>4}  "
              f"{scale[0]:.1f}, {recorded:.1f} -> {r.values['v_max_um_s']:.1f} +- {r.stderr['v_max_um_s']:.1f}; "
              f"{scale[1]:.1f} ({scale[2]:.1f}) um/s; "
              f"{plant.model.heading_noise_rad_sqrt_s:.3f} -> {r.values['heading_noise_rad_sqrt_s']:.3f}, "
              f"{plant.model.slip_max_um_s:.2f} -> {r.values['slip_max_um_s']:.2f}", flush=True)
    print(f"{label}: {within} of {len(seeds)} twins within 20 % on both", flush=True)
    return within


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=5.0, help="recording length (min) for the fit time")
    ap.add_argument("--fresh", type=int, default=5, help="fit time: plants drawn fresh (seeds 3000..)")
    ap.add_argument("--recovery", type=int, default=0, help="parameter recovery on N fresh plants (seeds 6000..)")
    ap.add_argument("--beyond", type=int, default=0,
                    help="parameter recovery on N plants drawn beyond the documented ranges (seeds 12000..)")
    ap.add_argument("--corner", type=int, default=0,
                    help="recovery on N plants whose heading noise is at least 0.6 of their turn cap (seeds 8000..)")
    ap.add_argument("--pipeline", type=int, default=0,
                    help="recovery on N fresh plants (seeds 10000..) recorded by `swarmbus up` and fitted from MCAP")
    ap.add_argument("--predictive", type=int, default=0, help="predictive check on N fresh plants (seeds 5000..)")
    ap.add_argument("--paper-variants", type=int, default=0,
                    help="predictive check on N fresh variants of the paper rig (seeds 300..), base the nominal rig")
    ap.add_argument("--seen", type=int, default=0,
                    help="recovery on the paper rig and N fresh variants of it (seeds 600..), rendered and detected "
                         "by the blob detector")
    ap.add_argument("--skip", type=int, default=0,
                    help="start K seeds into the fresh set (recovery 6000 + K.., pipeline 10000 + K.., predictive "
                         "5000 + K.., variants 300 + K.., seen 600 + K..)")
    ap.add_argument("--recovery-s", type=float, default=IDENTIFY_S,
                    help=f"recovery: recording length (s); by default what profiles/rig/identify.toml records "
                         f"({IDENTIFY_S:g} s); 150 is the shorter case the fit was developed on")
    ap.add_argument("--fps", type=float, default=10.0,
                    help="recovery, corner and pipeline: the camera's (and the commands') rate, frames/s (the "
                         "paper's: 10)")
    ap.add_argument("--dropped", type=float, default=0.0,
                    help="recovery and corner: the share of the frames the detector dropped (at random)")
    ap.add_argument("--stamp-jitter-s", type=float, default=0.0,
                    help="recovery and corner: how far (s, uniform) each detection's stamp is off its frame")
    ap.add_argument("--glitches", type=float, default=0.0,
                    help="recovery and corner: the share of the detections 50-300 um off (the detector taking "
                         "something else for the swarm)")
    ap.add_argument("--seeds", type=int, default=24, help="predictive: controller runs per plant and twin")
    ap.add_argument("--dev", action="store_true", help="also run the mode's development seeds, reported apart")
    ap.add_argument("--dev-only", action="store_true",
                    help="run the mode's development seeds only (no fresh seed is used: for developing the fit)")
    ap.add_argument("--noise-floor", action="store_true",
                    help="predictive: also run each plant on a second, disjoint set of seeds (the statistic's noise)")
    ap.add_argument("--floors", action="store_true",
                    help="measure the model-error floors on the development plants (identify.MODEL_ERROR_FLOOR)")
    args = ap.parse_args(argv)
    status = 0
    if args.floors:
        floors_table()
        return status
    dev = args.dev or args.dev_only
    in_process = fitted_in_process(args.recovery_s, args.fps, args.dropped, args.stamp_jitter_s, args.glitches)
    recorded = f"{args.recovery_s:g} s recordings at {args.fps:g} frames/s" + (
        f", {args.dropped:.0%} of the frames dropped, stamps up to {args.stamp_jitter_s * 1e3:g} ms off"
        if args.dropped or args.stamp_jitter_s else "") + (
        f", {args.glitches:.0%} of the detections glitches" if args.glitches else "")
    if args.recovery and dev and not recovery_table("recovery, development plants", RECOVERY_DEV, in_process,
                                                    recorded):
        status = 1
    if args.recovery and not args.dev_only:
        fresh = range(RECOVERY_FRESH + args.skip, RECOVERY_FRESH + args.skip + args.recovery)
        if not recovery_table("recovery, fresh plants", fresh, in_process, recorded):
            status = 1
    if args.beyond:
        fresh = range(BEYOND_FRESH + args.skip, BEYOND_FRESH + args.skip + args.beyond)
        beyond = fitted_in_process(args.recovery_s, args.fps, args.dropped, args.stamp_jitter_s, args.glitches,
                                   BEYOND_WIDEN)
        if not recovery_table(f"recovery beyond the documented ranges (each widened by {BEYOND_WIDEN:.0%} of its "
                              "width on both sides)", fresh, beyond, recorded):
            status = 1
    if args.corner and not recovery_table("recovery, plants with noisy turns", corner_seeds(args.corner, args.skip),
                                          in_process, recorded):
        status = 1
    if args.pipeline:
        fresh = range(PIPELINE_FRESH + args.skip, PIPELINE_FRESH + args.skip + args.pipeline)
        with tempfile.TemporaryDirectory() as tmp:
            if not recovery_table("recovery through the rig's pipeline, fresh plants", fresh,
                                  fitted_through_the_pipeline(Path(tmp), args.fps),
                                  f"`swarmbus up` of each plant's identification profile ({IDENTIFY_S:g} s at "
                                  f"{args.fps:g} frames/s), recorded to MCAP"):
                status = 1
    if args.seen:
        with tempfile.TemporaryDirectory() as tmp:
            seen = fitted_seen(Path(tmp))
            rendered = (f"the identification profile's {IDENTIFY_S:g} s, rendered and detected in one process, each "
                        f"fitted on its own profile")
            if not recovery_table("recovery on the rendered paper rig, hand-made", [None], seen, rendered,
                                  SEEN_TOLERANCES):
                status = 1
            fresh = range(SEEN_FRESH + args.skip, SEEN_FRESH + args.skip + args.seen)
            if not recovery_table("recovery on rendered paper-rig variants, fresh", fresh, seen, rendered,
                                  SEEN_TOLERANCES):
                status = 1
    if args.predictive and dev:
        predictive_table("predictive, development plants", PREDICTIVE_DEV, args.seeds, 5.0, args.noise_floor)
    if args.predictive and not args.dev_only:
        fresh = range(PREDICTIVE_FRESH + args.skip, PREDICTIVE_FRESH + args.skip + args.predictive)
        predictive_table("predictive, fresh plants", fresh, args.seeds, 5.0, args.noise_floor)
    if args.paper_variants and dev:
        paper_variant_table("paper-rig variants, development", VARIANTS_DEV, args.seeds, 5.0)
    if args.paper_variants and not args.dev_only:
        fresh = range(VARIANTS_FRESH + args.skip, VARIANTS_FRESH + args.skip + args.paper_variants)
        paper_variant_table("paper-rig variants, fresh", fresh, args.seeds, 5.0)
    if not (args.recovery or args.beyond or args.corner or args.pipeline or args.predictive or args.paper_variants
            or args.seen):
        fit_time(args.minutes, args.fresh)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
