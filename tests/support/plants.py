"""Random plants and their identification recordings, for the fit's tests and benchmark (not in the wheel).

A plant is drawn uniformly within RANGES (documented in docs/twin.md); its recording is the excitation of
profiles/rig/identify.toml (the ``excite`` law) driving the simulator's physics in-process at the camera
rate, with white detection jitter and the command latency, exactly as the simulator node schedules commands.
Only what a coil rig records is returned for the fit (commands and detections); the truth comes apart.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from swarmbus_plugins.excitation.law import Excitation, box_clearance, planned, safe_direction, schedule
from swarmbus_plugins.simulator.identify import (
    UNLIMITED_TURN_RATE,
    Commands,
    Detections,
    FitOptions,
    FitResult,
)
from swarmbus_plugins.simulator.physics import Drive, Setup, Simulation, SwarmModel, ribbon_length
from swarmbus_plugins.simulator.render import ribbon_centreline

from swarmbus.config.world import World
from swarmbus.contract.messages import Swarm

#: The range of every parameter drawn for a random plant (uniform).
RANGES: dict[str, tuple[float, float]] = {
    "command_latency_s": (0.05, 0.35),
    "tau_heading_s": (0.15, 0.8),
    "max_turn_rate_rad_s": (0.3, 1.5),
    "v_max_um_s": (20.0, 60.0),
    "speed_exponent": (0.7, 1.5),
    "tau_speed_s": (0.2, 0.8),
    "motion_bias_rad": (-0.15, 0.15),
    "drift_x_um_s": (-4.0, 4.0),
    "drift_y_um_s": (-4.0, 4.0),
    "noise_um_sqrt_s": (0.5, 4.0),
    "detection_jitter_um": (0.5, 5.0),
    "mobility_std": (0.0, 0.2),
    "heading_noise_rad_sqrt_s": (0.02, 0.3),
}

ARENA = World("identify-open", (4000.0, 4000.0))


@dataclass(frozen=True)
class Plant:
    """A plant: the simulator's model, its command latency and the detector's jitter."""

    model: SwarmModel
    latency_s: float
    jitter_um: float

    def truth(self) -> dict[str, float]:
        m = self.model
        return {"command_latency_s": self.latency_s, "tau_heading_s": m.tau_heading_s,
                "max_turn_rate_rad_s": m.max_turn_rate_rad_s, "v_max_um_s": m.v_max_um_s,
                "speed_exponent": m.speed_exponent, "tau_speed_s": m.tau_speed_s,
                "motion_bias_rad": m.motion_bias_rad, "drift_x_um_s": m.drift_um_s[0],
                "drift_y_um_s": m.drift_um_s[1], "noise_um_sqrt_s": m.noise_um_sqrt_s,
                "detection_jitter_um": self.jitter_um, "mobility_std": m.mobility_std,
                "heading_noise_rad_sqrt_s": m.heading_noise_rad_sqrt_s}


#: The physical limits of RANGES' values, for plants drawn beyond them (``draw_plant``'s ``widen``): a delay,
#: lag, speed, noise or mobility is not negative, a turn cap not near 0, a speed curve not flat.
PHYSICAL: dict[str, tuple[float, float]] = {
    "command_latency_s": (0.0, math.inf), "tau_heading_s": (0.05, math.inf), "max_turn_rate_rad_s": (0.15, math.inf),
    "v_max_um_s": (5.0, math.inf), "speed_exponent": (0.4, math.inf), "tau_speed_s": (0.05, math.inf),
    "noise_um_sqrt_s": (0.0, math.inf), "detection_jitter_um": (0.1, math.inf), "mobility_std": (0.0, 0.35),
    "heading_noise_rad_sqrt_s": (0.0, math.inf)}


def draw_plant(seed: int, widen: float = 0.0) -> Plant:
    """A plant drawn uniformly within RANGES, each range widened by ``widen`` of its width on both sides
    (within PHYSICAL): plants beyond the documented ranges, for ``tools/bench_fit.py --beyond``."""
    rng = np.random.default_rng(seed)
    v = {}
    for k, (lo, hi) in RANGES.items():
        low, high = PHYSICAL.get(k, (-math.inf, math.inf))
        v[k] = float(rng.uniform(max(low, lo - widen * (hi - lo)), min(high, hi + widen * (hi - lo))))
    model = SwarmModel(tau_heading_s=v["tau_heading_s"], max_turn_rate_rad_s=v["max_turn_rate_rad_s"],
                       v_max_um_s=v["v_max_um_s"], speed_exponent=v["speed_exponent"], tau_speed_s=v["tau_speed_s"],
                       motion_bias_rad=v["motion_bias_rad"], drift_um_s=(v["drift_x_um_s"], v["drift_y_um_s"]),
                       noise_um_sqrt_s=v["noise_um_sqrt_s"], heading_noise_rad_sqrt_s=v["heading_noise_rad_sqrt_s"],
                       mobility_std=v["mobility_std"], mobility_tau_s=20.0)
    return Plant(model, v["command_latency_s"], v["detection_jitter_um"])


@dataclass
class Record:
    """What a rig records (commands, detections) and the truth beside it."""

    commands: Commands
    detections: Detections
    truth_xy_um: np.ndarray
    #: The plant's whole mobility factor at every detection (time process, map and ceiling; 1 without them).
    mobility: np.ndarray

    def fitted_mobility(self, holdout: float = FitOptions.holdout) -> float:
        """The whole mobility factor's mean over the part of the recording a fit uses (all but the last
        ``holdout``): the day and the patches the fitted part saw."""
        return float(self.mobility[: int((1.0 - holdout) * len(self.mobility))].mean())


def excite(plant: Plant, seed: int, duration_s: float = 180.0, fps: float = 10.0,
           exc: Excitation | None = None, seen: bool = False) -> Record:
    """The plant driven by the excitation law for ``duration_s``, detected at ``fps`` with its jitter; with
    ``seen``, the detected centre is the mean of the ribbon's centre line as the camera draws it (bend and end
    shift included), not its reference point."""
    exc = exc or Excitation()
    w, h = ARENA.width_um, ARENA.height_um
    sim = Simulation(ARENA, replace(plant.model, contact_radius_um=100.0),
                     Setup(start_um=(w / 2, h / 2), n_targets=0, physics_um_per_px=20.0), seed=seed)
    rng = np.random.default_rng([seed, 77])
    plan = schedule(exc, seed, int(duration_s / exc.segment_s) + 2)
    clear = box_clearance(w, h)
    step_ns = int(round(1e9 / fps))
    latency_ns = int(round(plant.latency_s * 1e9))
    ct, ca, cg, det_t, dx, dy, dh, tx, mob = [], [], [], [], [], [], [], [], []
    for i in range(int(duration_s * fps) + 1):
        now = i * step_ns
        sim.advance(now)
        s = sim.swarm
        cx, cy = s.x_um, s.y_um
        if seen:
            pose = Swarm(stamp_ns=now, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad,
                         length_um=ribbon_length(s, sim.model))
            cx, cy = ribbon_centreline(pose, sim.shape, 100).mean(axis=0)
        x = cx + plant.jitter_um * rng.standard_normal()
        y = cy + plant.jitter_um * rng.standard_normal()
        axis = math.remainder(s.heading_rad + 0.03 * rng.standard_normal(), math.pi)
        det_t.append(now / 1e9)
        dx.append(x)
        dy.append(y)
        dh.append(axis)
        tx.append((s.x_um, s.y_um))
        mob.append(sim.mobility_factor())
        alpha, gamma = planned(exc, plan, now / 1e9)
        alpha = safe_direction(alpha, x, y, exc, clear)
        ct.append(now / 1e9)
        ca.append(alpha)
        cg.append(gamma)
        sim.schedule(now + latency_ns, Drive(alpha, gamma, True))
    n = len(ct)
    cmd = Commands(np.array(ct), np.array(ca), np.array(cg), np.ones(n, bool))
    det = Detections(np.array(det_t), np.array(dx), np.array(dy), np.array(dh), np.zeros(len(det_t), bool))
    return Record(cmd, det, np.array(tx), np.array(mob))


def busy_detector(rec: Record, dropped: float, stamp_s: float, seed: int) -> Record:
    """``rec`` as a busy detector on a PC records it: a share ``dropped`` of the frames not detected, and every
    detection stamped on its arrival, up to ``stamp_s`` off its frame."""
    rng = np.random.default_rng(seed)
    d = rec.detections
    kept = rng.random(len(d.t_s)) >= dropped
    stamps = d.t_s[kept] + rng.uniform(-stamp_s, stamp_s, int(kept.sum()))
    det = Detections(stamps, d.x_um[kept], d.y_um[kept], d.heading_rad[kept], d.lost[kept])
    return Record(rec.commands, det, rec.truth_xy_um[kept], rec.mobility[kept])


def glitching_detector(rec: Record, share: float, seed: int | list[int]) -> Record:
    """``rec`` as a detector that now and then takes something else for the swarm records it: a share ``share``
    of the detections 50-300 um off, in any direction."""
    rng = np.random.default_rng(seed)
    d = rec.detections
    bad = rng.random(len(d.t_s)) < share
    angle, off = rng.uniform(0.0, 2.0 * math.pi, int(bad.sum())), rng.uniform(50.0, 300.0, int(bad.sum()))
    x, y = d.x_um.copy(), d.y_um.copy()
    x[bad] += off * np.cos(angle)
    y[bad] += off * np.sin(angle)
    return replace(rec, detections=replace(d, x_um=x, y_um=y))


def write_mcap(record: Record, path: object, topics: tuple[str, ...] = ("command", "swarm")) -> None:
    """The record as a coil rig's MCAP recording: ``command`` and ``swarm`` messages only (no truth)."""
    import msgspec

    from swarmbus.contract.messages import Command
    from swarmbus.record.mcap_file import McapRecorder

    c, d = record.commands, record.detections
    messages: list[tuple[int, str, bytes, int]] = []  # log time (ns), topic, payload, stamp (ns)
    if "swarm" in topics:
        for i in range(len(d.t_s)):
            ns = int(round(d.t_s[i] * 1e9))
            msg = Swarm(stamp_ns=ns, x_um=float(d.x_um[i]), y_um=float(d.y_um[i]), heading_rad=float(d.heading_rad[i]),
                        length_um=200.0, confidence=1.0, lost=bool(d.lost[i]))
            messages.append((ns, "swarm", msgspec.json.encode(msg), ns))
    if "command" in topics:
        for i in range(len(c.t_s)):
            ns = int(round(c.t_s[i] * 1e9))
            cmd = Command(stamp_ns=ns, alpha_d_rad=float(c.alpha_rad[i]), gamma_v_rad=float(c.gamma_rad[i]),
                          enabled=bool(c.enabled[i]))
            messages.append((ns + 1, "command", msgspec.json.encode(cmd), ns))
    rec = McapRecorder(path)
    for log_ns, topic, payload, ns in sorted(messages, key=lambda m: m[0]):
        rec.write(topic, payload, log_ns, ns)
    rec.finish()


def twin_plant(values: dict[str, float], params: dict[str, object], base: Plant) -> Plant:
    """The plant a fit describes: the simulator params it sets (on the base model) and its jitter."""
    m = base.model
    drift = params["drift_um_s"]
    model = replace(m, tau_heading_s=float(params["tau_heading_s"]),
                    max_turn_rate_rad_s=float(params["max_turn_rate_rad_s"]), v_max_um_s=float(params["v_max_um_s"]),
                    speed_exponent=float(params["speed_exponent"]), tau_speed_s=float(params["tau_speed_s"]),
                    motion_bias_rad=float(params["motion_bias_rad"]), drift_um_s=(float(drift[0]), float(drift[1])),
                    noise_um_sqrt_s=float(params["noise_um_sqrt_s"]), mobility_std=float(params["mobility_std"]),
                    heading_noise_rad_sqrt_s=float(params["heading_noise_rad_sqrt_s"]),
                    slip_max_um_s=float(params["slip_max_um_s"]),
                    end_exchange_um=float(params.get("end_exchange_um", m.end_exchange_um)))
    return Plant(model, float(params["command_latency_s"]), float(values["detection_jitter_um"]))


def follow_errors(plant: Plant, seeds: range, duration_s: float = 80.0) -> np.ndarray:
    """Distance errors (um, all seeds pooled) of the SM controller (gains/sm.toml) following the Fig. 7 circle
    on ``plant``, through the in-process loop (the very code of the nodes)."""
    import tomllib
    from pathlib import Path

    from swarmbus_plugins.controllers import loop
    from swarmbus_plugins.controllers.nodes import law_of
    from swarmbus_plugins.paths.fixed import FixedPath, build_points

    from swarmbus.contract.params import build_params

    root = Path(__file__).resolve().parents[2] / "profiles" / "ab"
    gains = tomllib.loads((root / "gains" / "sm.toml").read_text())["nodes"]["controller"]["params"]
    base = tomllib.loads((root / "circle-base.toml").read_text())["nodes"]
    shared = {k: v for k, v in base["controller"]["params"].items() if k != "stop_at_end"}
    law, shaping, tau = law_of("sm", {**shared, **gains})
    world = World("open", (3000.0, 3000.0))
    pts = build_points(build_params(FixedPath, base["path"]["params"], where="circle"), world)
    rig = loop.Rig(step_s=0.1, fps=10.0, detect_noise_um=plant.jitter_um, latency_s=plant.latency_s,
                   model=replace(plant.model, contact_radius_um=100.0))
    errs = [loop.run(law, shaping, pts, seed=s, duration_s=duration_s, rig=rig, world=world, derivative_tau_s=tau,
                     start_um=(1500.0, 1000.0), start_heading_rad=0.0).error_um for s in seeds]
    return np.concatenate(errs)


def error_stats(plant: Plant, seeds: range) -> tuple[float, float]:
    """The mean and 95th percentile (um) of :func:`follow_errors`: what the predictive check compares."""
    e = follow_errors(plant, seeds)
    return float(e.mean()), float(np.percentile(e, 95))


def turn_time_s(tau_s: float, rate_rad_s: float, latency_s: float, turn_rad: float = math.pi / 2) -> float:
    """Time from a command to 90 % of a turn of ``turn_rad`` (latency, lag and rate cap in series)."""
    rate = math.inf if rate_rad_s <= 0 else rate_rad_s
    h, t, dt = 0.0, latency_s, 0.002
    while h < 0.9 * turn_rad and t < 60.0:
        h += max(-rate * dt, min(rate * dt, (turn_rad - h) * (1.0 - math.exp(-dt / tau_s))))
        t += dt
    return t


def _rel(a: float, b: float) -> float:
    return abs(a / b - 1.0)


def _turn(t: dict[str, float], f: dict[str, float]) -> float:
    cap = f["max_turn_rate_rad_s"] if f["max_turn_rate_rad_s"] < UNLIMITED_TURN_RATE else 0.0
    return _rel(turn_time_s(f["tau_heading_s"], cap, f["command_latency_s"]),
                turn_time_s(t["tau_heading_s"], t["max_turn_rate_rad_s"], t["command_latency_s"]))


#: The recovery tolerances (docs/twin.md, "Proof that fitting works"), one per identifiable quantity: its name,
#: and (error, limit) from the truth t, the fit f, its standard errors se and the fitted part's mean mobility m;
#: the quantity is recovered when error <= limit. Lags in series are checked as the responses they make, and the
#: speed scale as v_max times the mean mobility (a recording cannot tell a slow swarm from a fast one on a slow
#: day).
Check = Callable[[dict[str, float], dict[str, float], dict[str, float], float], tuple[float, float]]
TOLERANCES: dict[str, Check] = {
    "v_max x mean mobility (rel 12 %)": lambda t, f, se, m: (_rel(f["v_max_um_s"], t["v_max_um_s"] * m), 0.12),
    "speed_exponent (+-0.2)": lambda t, f, se, m: (abs(f["speed_exponent"] - t["speed_exponent"]), 0.2),
    "latency + tau_speed (rel 20 %)": lambda t, f, se, m: (
        _rel(f["command_latency_s"] + f["tau_speed_s"], t["command_latency_s"] + t["tau_speed_s"]), 0.2),
    "right-angle turn time (rel 25 %)": lambda t, f, se, m: (_turn(t, f), 0.25),
    "command_latency_s (+-0.15 s)": lambda t, f, se, m: (abs(f["command_latency_s"] - t["command_latency_s"]), 0.15),
    "motion_bias_rad (+-0.08)": lambda t, f, se, m: (abs(f["motion_bias_rad"] - t["motion_bias_rad"]), 0.08),
    "drift (+-2 um/s per axis)": lambda t, f, se, m: (max(abs(f["drift_x_um_s"] - t["drift_x_um_s"]),
                                                          abs(f["drift_y_um_s"] - t["drift_y_um_s"])), 2.0),
    "detection_jitter_um (rel 12 %)": lambda t, f, se, m: (_rel(f["detection_jitter_um"], t["detection_jitter_um"]),
                                                           0.12),
    "noise_um_sqrt_s (3 stderr + 0.5)": lambda t, f, se, m: (abs(f["noise_um_sqrt_s"] - t["noise_um_sqrt_s"]),
                                                             3 * se["noise_um_sqrt_s"] + 0.5),
    "mobility_std (3 stderr + 0.02)": lambda t, f, se, m: (abs(f["mobility_std"] - t["mobility_std"]),
                                                           3 * se["mobility_std"] + 0.02),
    "heading_noise_rad_sqrt_s (3 stderr + 0.01)": lambda t, f, se, m: (
        abs(f["heading_noise_rad_sqrt_s"] - t["heading_noise_rad_sqrt_s"]), 3 * se["heading_noise_rad_sqrt_s"] + 0.01),
}


#: A rendered rig's (tests/support/rendered.py): its jitter is the frames' own, not a plant value, and a seen
#: ribbon's slip and end exchange are read too, each in the noise terms' form (3 stderr + a floor).
SEEN_TOLERANCES: dict[str, Check] = {
    **{name: check for name, check in TOLERANCES.items() if not name.startswith("detection_jitter_um")},
    "slip_max_um_s (3 stderr + 1 um/s)": lambda t, f, se, m: (abs(f["slip_max_um_s"] - t["slip_max_um_s"]),
                                                              3 * se["slip_max_um_s"] + 1.0),
    "end_exchange_um (3 stderr + 1 um)": lambda t, f, se, m: (abs(f["end_exchange_um"] - t["end_exchange_um"]),
                                                              3 * se["end_exchange_um"] + 1.0),
}


def recovery(plant: Plant, rec: Record, result: FitResult,
             holdout: float = FitOptions.holdout) -> dict[str, tuple[float, float]]:
    """(error, limit) of every quantity in TOLERANCES for one fit of ``rec``."""
    return checked(plant, result.values, result.stderr, rec.fitted_mobility(holdout))


def checked(plant: Plant, values: dict[str, float], stderr: dict[str, float], mean_mobility: float,
            tolerances: dict[str, Check] = TOLERANCES) -> dict[str, tuple[float, float]]:
    """(error, limit) of every quantity in ``tolerances`` for fitted ``values`` and ``stderr``, the fitted part
    of the recording having had the whole mobility factor's mean ``mean_mobility``."""
    return {name: check(plant.truth(), values, stderr, mean_mobility) for name, check in tolerances.items()}
