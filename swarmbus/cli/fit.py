"""``swarmbus fit RUN.mcap --base P.toml --out TWIN.toml``: a digital twin identified from a recording.

Only the recording's ``command`` and ``swarm`` topics are read, so a coil rig's recording (no truth) works.
The base profile's actuator node picks the fitter (a plugin registers it through the ``register_fitters``
hook, :mod:`swarmbus.contract.hookspecs`); the twin profile extends the base and sets what the fitter
identified, so ``swarmbus up TWIN.toml`` runs it.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from swarmbus.config.profile import load_profile
from swarmbus.config.registry import registry
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.hookspecs import FittedPlant
from swarmbus.record.mcap_file import read_recording

RECORD_HINT = ("record one with `swarmbus up profiles/rig/identify.toml --record RUN.mcap` (a safe excitation "
               "of a few minutes)")


def fitters() -> dict[str, Callable[..., FittedPlant]]:
    """Every registered fitter, by the actuator plugin it identifies."""
    out: dict[str, Callable[..., FittedPlant]] = {}
    registry().pm.hook.register_fitters(register=out.__setitem__)
    return out


def recorded_arrays(run: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The recording's command and swarm topics as arrays (stamps in s); clear errors when one is missing."""
    rec = read_recording(run, topics={"command", "swarm"})
    cmds, dets = rec.topic("command"), rec.topic("swarm")
    if not cmds and not dets:
        raise SwarmbusError(f"{run}: the recording has neither a 'command' nor a 'swarm' topic; fit needs both "
                            f"(what the field was told and where the swarm was seen); {RECORD_HINT}.")
    if not cmds:
        raise SwarmbusError(f"{run}: the recording has no 'command' topic, so there is nothing the swarm answered "
                            f"to; record the controller's commands too (the recorder keeps every topic by "
                            f"default); {RECORD_HINT}.")
    if not dets:
        raise SwarmbusError(f"{run}: the recording has no 'swarm' topic, so the swarm's motion is unknown; record a "
                            f"run with a detector node; {RECORD_HINT}.")
    c = {"t_s": np.array([m.data.get("stamp_ns", m.stamp_ns) for m in cmds], float) / 1e9,
         "alpha_rad": np.array([m.data.get("alpha_d_rad", 0.0) for m in cmds], float),
         "gamma_rad": np.array([m.data.get("gamma_v_rad", 0.0) for m in cmds], float),
         "enabled": np.array([bool(m.data.get("enabled", True)) for m in cmds])}
    s = {"t_s": np.array([m.data.get("stamp_ns", m.stamp_ns) for m in dets], float) / 1e9,
         "x_um": np.array([m.data.get("x_um", 0.0) for m in dets], float),
         "y_um": np.array([m.data.get("y_um", 0.0) for m in dets], float),
         "heading_rad": np.array([m.data.get("heading_rad", 0.0) for m in dets], float),
         "lost": np.array([bool(m.data.get("lost", False)) for m in dets])}
    return c, s


def _actuator_plugin(base: Path, nodes: dict[str, Any]) -> str:
    reg = registry()
    actuators = [spec.get("plugin") for spec in nodes.values()
                 if spec.get("plugin") in reg.plugins and reg.plugins[spec["plugin"]].kind == "actuator"]
    if not actuators:
        raise SwarmbusError(f"{base}: the base profile has no actuator node (key nodes.<name>.plugin); the twin "
                            f"needs one whose plant a fitter identifies: {', '.join(sorted(fitters())) or 'none'}.")
    return str(actuators[0])


def toml_value(v: Any) -> str:
    """A profile value (bool, number, string or a list of them) as TOML writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(float(v)) if isinstance(v, float) else str(v)


def twin_text(run: Path, base: Path, out: Path, fitted: FittedPlant, command: str) -> str:
    """The twin profile: extends the base, sets the fitted node params, says where it came from."""
    rel = Path(os.path.relpath(base.resolve(), out.resolve().parent)).as_posix()
    p = fitted.prediction
    lines = [f"# A digital twin of the swarm recorded in {run.name}, identified by: {command}",
             f"# Held-out prediction RMS: {p.get('one_step_rms_um', math.nan):.2f} um one detection ahead, "
             f"{p.get('horizon_rms_um', math.nan):.2f} um over {p.get('horizon_s', math.nan):g} s.",
             *(f"# {n}" for n in fitted.notes),
             f'extends = "{rel}"',
             f'description = "digital twin of {run.name} (swarmbus fit), on {base.name}"', ""]
    for node, params in fitted.nodes.items():
        lines.append(f"[nodes.{node}.params]")
        for k, v in params.items():
            se = fitted.twin_stderr.get(k, fitted.stderr.get(k))
            lines.append(f"{k} = {toml_value(v)}" + (f"  # +- {se:.3g}" if se is not None else ""))
        lines.append("")
    return "\n".join(lines)


def fit(run: Path = typer.Argument(..., help="The recording (MCAP) to identify the plant from."),
        base: Path = typer.Option(..., "--base", help="The profile the twin extends (with a simulator node)."),
        out: Path = typer.Option(..., "--out", help="Where to write the twin profile (TOML)."),
        holdout: float = typer.Option(0.25, "--holdout", help="Fraction at the end held out for the check."),
        horizon: float = typer.Option(2.0, "--horizon", help="Prediction horizon of the check (s).")) -> None:
    """Identify the plant from a recording's command and swarm topics; write a twin profile that extends BASE."""
    console = Console()
    if not 0.05 <= holdout <= 0.5:
        raise SwarmbusError(f"--holdout must be within 0.05 and 0.5 (a fraction of the recording), not {holdout}.")
    if not 0.2 <= horizon <= 10.0:
        raise SwarmbusError(f"--horizon must be within 0.2 and 10 s, not {horizon}.")
    nodes = load_profile(base).data.get("nodes", {})  # every key of the base checked, with its own clear errors
    actuator = _actuator_plugin(base, nodes)
    found = fitters()
    if actuator not in found:
        raise SwarmbusError(f"{base}: no fitter identifies the plant of the actuator plugin {actuator!r}; fitters "
                            f"are registered for: {', '.join(sorted(found)) or 'none'}. Use a base profile with "
                            f"one of those actuators (the twin runs on it).")
    commands, swarm = recorded_arrays(run)
    t0 = time.perf_counter()
    what = f"fitting the {actuator} plant to {len(swarm['t_s'])} detections and {len(commands['t_s'])} commands"
    with Console(stderr=True).status(what) as status:  # progress on stderr, as every command's
        def progress(stage: str) -> None:
            status.update(f"fit at {time.perf_counter() - t0:.0f} s: {stage}")

        fitted = found[actuator](commands, swarm, nodes, {"holdout": holdout, "horizon_s": horizon,
                                                          "progress": progress})
    elapsed = time.perf_counter() - t0
    table = Table(title=f"{run.name}: identified plant ({elapsed:.1f} s)", header_style="bold")
    table.add_column("parameter")
    table.add_column("value", justify="right")
    table.add_column("std. error", justify="right")
    for k, v in fitted.values.items():
        se = fitted.stderr.get(k)
        table.add_row(k, f"{v:.4g}", "—" if se is None else f"{se:.2g}")
    console.print(table)
    p = fitted.prediction
    console.print(f"held-out prediction RMS: one detection ahead {p.get('one_step_rms_um', math.nan):.2f} um "
                  f"(constant velocity: {p.get('one_step_baseline_rms_um', math.nan):.2f} um); over "
                  f"{p.get('horizon_s', horizon):g} s {p.get('horizon_rms_um', math.nan):.2f} um (constant "
                  f"velocity: {p.get('horizon_baseline_rms_um', math.nan):.2f} um)", highlight=False)
    for note in fitted.notes:
        console.print(f"note: {note}", highlight=False)
    out.parent.mkdir(parents=True, exist_ok=True)
    command = f"swarmbus fit {run} --base {base} --out {out}"
    out.write_text(twin_text(run, base, out, fitted, command))
    load_profile(out)  # the twin must load; a fitter's bad value is caught here, not at `swarmbus up`
    console.print(f"wrote {out}: `swarmbus up {out}` runs the twin", highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(fit)
