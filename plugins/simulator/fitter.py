"""The simulator's fitter for `swarmbus fit`: from recorded arrays and the base profile to a FittedPlant.

The node glue of :mod:`.identify`: it reads the known structure from the base profile's simulator node
(gamma_m, head-tail symmetry, the mobility's correlation time, and the effects the twin inherits: flows, slip,
heading noise, shape, the mobility map and ceiling), runs the fit and names what the twin sets: the simulator
node's plant parameters (:mod:`.twin`) and, when the base detects with the ``truth`` detector, its noise as the
identified jitter. Any other detector sees the ribbon (the ``blob`` detector on rendered frames, a camera on a
rig): the fit then models the seen centre's bend (as much of it as the blob detector finds on the base's
frames), reads its end exchange, and the jitter, which comes from the picture, is only reported; with the blob
detector, the diffusion is corrected by the bias the same read shows on the twin's replay (:mod:`.seen_bias`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from swarmbus_plugins.detectors.blob import BlobDetector, BlobParams, vision_config
from swarmbus_plugins.detectors.truth import TruthParams
from swarmbus_plugins.simulator.identify import (
    NAMES,
    Commands,
    Detections,
    FitOptions,
    FitResult,
    fit,
    frame_grid,
)
from swarmbus_plugins.simulator.node import Simulator, SimulatorParams, render_options, swarm_model
from swarmbus_plugins.simulator.physics import SwarmModel
from swarmbus_plugins.simulator.seen_bend import seen_bend_gain
from swarmbus_plugins.simulator.seen_bias import REPLAY_SEEDS, REREAD, corrected, replay_rendered
from swarmbus_plugins.simulator.twin import seen_spread_law, simulator_params, twin_mobility_stderr

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.hookspecs import FittedPlant
from swarmbus.contract.params import build_params


def _node_of(nodes: dict[str, Any], plugins: tuple[str, ...]) -> str | None:
    return next((name for name, spec in nodes.items() if spec.get("plugin") in plugins), None)


def base_simulator(base_nodes: dict[str, Any]) -> tuple[str, Simulator]:
    """The base profile's simulator node: its name and its parameters, defaults included."""
    sim = _node_of(base_nodes, ("simulator",))
    if sim is None:
        raise SwarmbusError("the base profile has no simulator node; the twin is a simulator, so --base must be a "
                            "profile with one (e.g. profiles/rig/paper.toml or profiles/ab/fig8-base.toml).")
    return sim, build_params(Simulator, base_nodes[sim].get("params", {}), where=f"nodes.{sim}.params")


def blob_params(base_nodes: dict[str, Any]) -> BlobParams | None:
    """The base's blob detector's parameters, defaults included (None: the base has no blob detector)."""
    blob = _node_of(base_nodes, ("blob",))
    return None if blob is None else build_params(BlobDetector, base_nodes[blob].get("params", {}),
                                                  where=f"nodes.{blob}.params")


def fit_options(sim_params: Simulator, base_nodes: dict[str, Any], options: dict[str, Any]) -> FitOptions:
    """The fit's options for a base: its simulator's model (``sim_params``) gives the structure the fit takes as
    known; a truth detector reports the reference point itself, any other sees the ribbon, bent and exchanging
    ends, and a blob detector sees as much of the bend as it finds on the simulator's frames."""
    rendered = _node_of(base_nodes, ("truth",)) is None
    params = blob_params(base_nodes)
    gain = 1.0
    if rendered and params is not None:
        gain = seen_bend_gain(render_options(sim_params), vision_config(params, sim_params.um_per_px),
                              sim_params.swarm_length_um)
    return FitOptions(base=swarm_model(sim_params), rendered=rendered, seen_bend_gain=gain,
                      holdout=float(options.get("holdout", 0.25)), horizon_s=float(options.get("horizon_s", 2.0)))


def recorded_inputs(commands: dict[str, np.ndarray], swarm: dict[str, np.ndarray]) -> tuple[Commands, Detections]:
    """The recorded arrays (swarmbus.cli.fit.recorded_arrays) as the fit's inputs."""
    return (Commands(commands["t_s"], commands["alpha_rad"], commands["gamma_rad"], commands["enabled"]),
            Detections(swarm["t_s"], swarm["x_um"], swarm["y_um"], swarm["heading_rad"], swarm["lost"]))


def _mobility_note(result: FitResult, base: SwarmModel, params: dict[str, Any]) -> str:
    """What the twin made of the fitted speed scale and mobility std under the base's mobility map and ceiling."""
    v = result.values
    note = (f"the fitted v_max ({v['v_max_um_s']:.1f} um/s) and mobility std ({v['mobility_std']:.3f}) are the "
            f"swarm's whole mobility, which the twin makes of its time factor, the base's mobility map "
            f"({base.mobility_patch_std:g}) and its ceiling ({base.mobility_ceiling:g}): so the twin's v_max_um_s is "
            f"{params['v_max_um_s']:.1f} and its mobility_std {params['mobility_std']:.3f}")
    map_alone = seen_spread_law(base, result.track)(0.0)
    if params["mobility_std"] > 0.0 or map_alone <= v["mobility_std"]:
        return (f"{note}, which give the fitted mean, and the fitted spread over this recording's path "
                f"(docs/twin.md, section 3)")
    note = (f"{note}; over this recording's path the map alone spreads the speed by {map_alone:.3f}, more than it "
            f"showed ({v['mobility_std']:.3f} +- {result.stderr['mobility_std']:.2g}), so the twin's spread is the "
            f"map's")
    if map_alone > v["mobility_std"] + 2.0 * result.stderr["mobility_std"]:
        note += " (more than 2 errors above it: if the substrate is more uniform, lower the base's mobility_patch_std)"
    return f"{note} (docs/twin.md, section 3)"


def detection_rate_notes(recorded_t_s: np.ndarray, base_rate_hz: float, where: str) -> list[str]:
    """A note where the recording's camera ran at another rate than the twin's (``base_rate_hz``, set by the base
    at ``where``): the fit reads the plant at any camera rate, but the twin's loop runs at the base's. The rate
    is the camera's frame grid's (``identify.frame_grid``), not the detections' median interval, which frames a
    busy detector dropped lengthen (the twin's detector drops as many)."""
    t = np.sort(np.asarray(recorded_t_s, float))
    if len(t) < 2 or base_rate_hz <= 0:
        return []
    rate = 1.0 / frame_grid(t)[1]
    if abs(rate / base_rate_hz - 1.0) < 0.05:
        return []
    return [f"the recording's frames came {rate:.3g} times a second, the twin's come {base_rate_hz:g} times a "
            f"second ({where} of the base): the twin has this swarm's plant but runs its loop at the base's rate; "
            f"to study this rig's loop, set {where} to {rate:.3g} in the twin"]


#: The least share of dropped frames or glitches the twin's detector is given (below it, none).
FAULT_SHARE_SET = 0.005


def twin_detector_faults(detector: dict[str, float]) -> dict[str, float]:
    """The truth detector's params for the recording's detector's faults (:attr:`FitResult.detector`): the
    shares from FAULT_SHARE_SET on, within what the detector allows, and the glitches' distance with theirs."""
    most = {f.name: f.metadata["le"] for f in dataclasses.fields(TruthParams)}
    faults = {k: min(v, most[k]) for k, v in detector.items() if k != "glitch_um" and v >= FAULT_SHARE_SET}
    if "glitch_share" in faults:
        faults["glitch_um"] = detector["glitch_um"]
    return faults


def _faults_note(faults: dict[str, float], det: str | None, sim: str) -> str:
    """What the fit says of the recording's detector's faults, and where the twin has them: a truth detector
    drops and glitches, a rendered base's camera drops its frames (its blob detector does not glitch)."""
    said = []
    if "dropped_share" in faults:
        said.append(f"dropped {faults['dropped_share']:.1%} of the camera's frames")
    if "glitch_share" in faults:
        said.append(f"took something else for the swarm on {faults['glitch_share']:.1%} of its detections "
                    f"(glitches, typically {faults['glitch_um']:.0f} um off)")
    if det:
        where = f"the twin's detector (nodes.{det}) has them too, so its loop meets them as this rig's does"
    else:
        where = (f"the twin's camera drops as many frames (nodes.{sim}.params.camera_drop_share)"
                 if "dropped_share" in faults else "the twin's camera drops none")
        where += "; the base's blob detector does not glitch" if "glitch_share" in faults else ""
    return f"the recording's detector {' and '.join(said)}: {where}"


def fit_on_base(cmd: Commands, det: Detections, base_nodes: dict[str, Any],
                options: dict[str, Any]) -> tuple[FitResult, FitOptions]:
    """The fit of a recording on a base (and the options it took): where a blob detector sees the ribbon, its
    diffusion corrected for its bias (:func:`_seen_bias_corrected`). ``options["progress"]``, where given, is told
    each stage as it starts."""
    progress: Callable[[str], None] = options.get("progress") or (lambda stage: None)
    sim_params = base_simulator(base_nodes)[1]
    opt = fit_options(sim_params, base_nodes, options)
    progress("identifying the plant")
    result = fit(cmd, det, opt)
    blob = blob_params(base_nodes)
    if opt.rendered and blob is not None:
        result = _seen_bias_corrected(result, cmd, det, opt, sim_params, blob, progress)
    return result, opt


def _seen_bias_corrected(result: FitResult, cmd: Commands, det: Detections, opt: FitOptions,
                         sim_params: SimulatorParams, blob: BlobParams, progress: Callable[[str], None]) -> FitResult:
    """``result`` with a seen ribbon's diffusion corrected by the bias the same read shows on its twin replayed
    under the recording's commands (:mod:`.seen_bias`, once per REPLAY_SEEDS), the slip, the end exchange and the
    diffusion then read again beside it (``seen_bias.REREAD``), and a note that says so (or why not)."""
    twin = dataclasses.replace(sim_params, **simulator_params(result, opt.base, sim_params.substep_s),
                               camera_drop_share=result.detector.get("dropped_share", 0.0))
    plant = (tuple(result.values[name] for name in NAMES), result.values["command_latency_s"])
    held = dataclasses.replace(opt, base=swarm_model(twin), held=plant)
    try:
        reruns = []
        for i, seed in enumerate(REPLAY_SEEDS):
            progress(f"replaying the twin ({i + 1} of {len(REPLAY_SEEDS)}) for the diffusion's bias")
            reruns.append(fit(*replay_rendered(cmd, det, twin, blob, seed), held))
    except SwarmbusError as e:
        return dataclasses.replace(result, notes=[*result.notes, f"the seen ribbon's diffusion is as read, not "
                                                                  f"corrected for its bias: {e}"])
    diffusion = corrected(result.values, [r.values for r in reruns], [r.stderr for r in reruns])
    if not diffusion:
        return dataclasses.replace(result, notes=[*result.notes, "the seen ribbon's diffusion is as read, not "
                                                                  "corrected for its bias: its twin's recordings "
                                                                  "could not tell it"])
    q, q_corrected = result.values["noise_um_sqrt_s"], diffusion["noise_um_sqrt_s"]
    twins = ", ".join(f"{r.values['noise_um_sqrt_s']:.3g}" for r in reruns)
    note = (f"a seen ribbon's diffusion, read beside what the fit's model leaves out of its errors, is corrected by "
            f"the bias the same read shows on its twin replayed under this recording's commands: noise_um_sqrt_s "
            f"{q:.3g} -> {q_corrected:.3g} (its twins of {q:.3g} read {twins})")
    progress("reading the slip and the end exchange again")
    again = fit(cmd, det, dataclasses.replace(opt, held=plant, seen_diffusion_um_sqrt_s=q_corrected))
    values = {name: again.values[name] for name in REREAD if name in again.values}
    errors = {name: again.stderr[name] for name in values}
    moved = ", ".join(f"{name} {result.values[name]:.3g} -> {values[name]:.3g}" for name in REREAD[:-1]
                      if name in values)
    note += (f"; beside that diffusion the slip and the end exchange are read again ({moved}), and beside them "
             f"the diffusion: {values['noise_um_sqrt_s']:.3g} (docs/twin.md, section 5)")
    return dataclasses.replace(result, values={**result.values, **values}, stderr={**result.stderr, **errors},
                               notes=[*result.notes, note])


def fit_simulator(commands: dict[str, np.ndarray], swarm: dict[str, np.ndarray], base_nodes: dict[str, Any],
                  options: dict[str, Any]) -> FittedPlant:
    """Identify the simulator's plant; see :func:`swarmbus.contract.hookspecs.register_fitters`."""
    sim, sim_params = base_simulator(base_nodes)
    result, opt = fit_on_base(*recorded_inputs(commands, swarm), base_nodes, options)
    det = _node_of(base_nodes, ("truth",))
    params = simulator_params(result, opt.base, sim_params.substep_s)
    nodes: dict[str, dict[str, Any]] = {sim: params}
    notes = list(result.notes)
    twin_stderr: dict[str, float] = {}
    if opt.base.mobility_structured:
        twin_stderr = twin_mobility_stderr(result, opt.base)
        notes.append(_mobility_note(result, opt.base, params))
    if opt.rendered:
        notes.append("the detections are taken as a camera's view of the ribbon (the base has no truth "
                     "detector): its bend is modelled as the base's shape has it (bend_follow, bend_tau_s) and its "
                     "end exchange read from the errors along its axis (end_tau_s the base's)")
        notes += detection_rate_notes(swarm["t_s"], sim_params.camera_fps, f"nodes.{sim}.params.camera_fps")
    else:  # the truth detector passes the simulator's every tick on
        rate = base_nodes[sim].get("rate_hz", Simulator.default_rate_hz)
        notes += detection_rate_notes(swarm["t_s"], float(rate), f"nodes.{sim}.rate_hz (and [clock] step_s)")
    faults = twin_detector_faults(result.detector)
    if det is not None:
        jitter = result.values["detection_jitter_um"]
        read = math.isfinite(result.stderr["detection_jitter_um"])  # else unread: the base's
        if detector := ({"noise_um": round(jitter, 4)} if read else {}) | faults:
            nodes[det] = detector
    elif _node_of(base_nodes, ("blob",)) is not None:
        notes.append(f"the detection jitter ({result.values['detection_jitter_um']:.2f} um per axis) is reported, "
                     f"not set: the base's blob detector gets its jitter from the rendered frames")
    if opt.rendered and "dropped_share" in faults:
        params["camera_drop_share"] = faults["dropped_share"]
    if faults:
        notes.append(_faults_note(faults, det, sim))
    return FittedPlant(result.values, result.stderr, result.prediction, nodes, notes, twin_stderr)
