"""``swarmbus calibrate``: one command for each number a rig needs before its first automatic run.

Each writes a profile fragment (``--out``) that the rig profile names in ``extends``, so the measured values
live in one file with the command and date that produced them:

- ``scale IMAGE --pitch-um P``: um per pixel from an image of a calibration grid or stage micrometer;
- ``coil READINGS.csv``: each coil axis' mT per A, offset and nonlinearity from gaussmeter readings (the
  guided mode ``coil --guided P.toml`` steps the currents through the driver and asks for each reading);
- ``axes P.toml``: drives the swarm in a few field directions, watches where it goes, and fits the rotation
  and mirror between the camera's and the coil's axes.
"""

from __future__ import annotations

import csv
import json
import math
from datetime import datetime
from pathlib import Path
from typing import Any

import cv2
import typer
from rich.console import Console
from rich.table import Table

from swarmbus.config.profile import load_profile
from swarmbus.config.registry import registry
from swarmbus.contract.actuation import CurrentHolder
from swarmbus.contract.errors import SwarmbusError
from swarmbus.rig.calibration import AxisFit, coil_fit, grid_scale

calibrate_app = typer.Typer(no_args_is_help=True, help="Calibrate a rig: image scale, coil field per ampere, "
                                                       "camera axes against coil axes.")
AXES = ("x", "y", "z")
#: A field at 0 A above this is worth a word: twice the earth's field.
OFFSET_WARN_MT = 0.1


def write_fragment(out: Path | None, command: str, summary: str, node: str, values: dict[str, Any]) -> str:
    """The profile fragment (TOML) that sets ``values`` in ``[nodes.NODE.params]``; written to ``out`` if given."""
    lines = [f"# {command}", f"# {datetime.now().astimezone():%Y-%m-%d %H:%M %Z}: {summary}",
             f"[nodes.{node}.params]"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in values.items()]
    text = "\n".join(lines) + "\n"
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    return text


@calibrate_app.command("scale")
def scale(image: Path = typer.Argument(..., help="Image of a calibration grid, dot grid or stage micrometer."),
          pitch_um: float = typer.Option(..., "--pitch-um", help="The target's pitch in micrometres."),
          node: str = typer.Option("detector", "--node", help="The detector node whose um_per_px is set."),
          out: Path = typer.Option(None, "--out", help="Write the profile fragment here."),
          as_json: bool = typer.Option(False, "--json", help="Print the result as JSON.")) -> None:
    """Measure the image scale (um per pixel) from a periodic calibration target, with its uncertainty."""
    gray = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
    if gray is None:
        raise SwarmbusError(f"{image}: not an image OpenCV can read (PNG, JPEG, TIFF, BMP, ...).")
    fit = grid_scale(gray, pitch_um)
    summary = f"{fit.um_per_px:.5f} +- {fit.uncertainty_um_per_px:.5f} um/px"
    fragment = write_fragment(out, f"swarmbus calibrate scale {image} --pitch-um {pitch_um:g}", summary, node,
                              {"um_per_px": round(fit.um_per_px, 6)})
    if as_json:
        typer.echo(json.dumps({"um_per_px": fit.um_per_px, "uncertainty_um_per_px": fit.uncertainty_um_per_px,
                               "period_px": fit.period_px, "period2_px": fit.period2_px,
                               "angle_deg": math.degrees(fit.angle_rad), "tiles": fit.tiles,
                               "fragment": str(out) if out else None}))
        return
    grid = "parallel rulings" if fit.period2_px is None else f"a grid (second period {fit.period2_px:.3f} px)"
    Console().print(f"scale: [bold]{summary}[/bold] (period {fit.period_px:.3f} px of {grid}, rulings at "
                    f"{math.degrees(fit.angle_rad):.2f} deg, spread over {fit.tiles} tiles)")
    typer.echo(fragment if out is None else f"wrote {out}")


def read_readings(path: Path) -> dict[str, tuple[list[float], list[float]]]:
    """A gaussmeter CSV with columns axis, current_A, field_mT as {axis: (currents, fields)}."""
    try:
        rows = list(csv.DictReader(path.read_text().splitlines()))
    except OSError as exc:
        raise SwarmbusError(f"{path}: cannot read the readings: {exc.strerror}.") from None
    need = {"axis", "current_A", "field_mT"}
    if not rows or not need <= set(rows[0]):
        raise SwarmbusError(f"{path}: a readings file has a header line with the columns axis, current_A, field_mT "
                            f"(one reading a line, axis x, y or z); found {sorted(rows[0]) if rows else 'no lines'}.")
    out: dict[str, tuple[list[float], list[float]]] = {a: ([], []) for a in AXES}
    for n, row in enumerate(rows, start=2):
        axis = row["axis"].strip().lower()
        try:
            current, field = float(row["current_A"]), float(row["field_mT"])
        except (TypeError, ValueError):
            raise SwarmbusError(f"{path}: line {n}: current_A and field_mT must be numbers, not "
                                f"{row['current_A']!r}, {row['field_mT']!r}.") from None
        if axis not in out:
            raise SwarmbusError(f"{path}: line {n}: axis {row['axis']!r}; allowed: x, y, z.")
        out[axis][0].append(current)
        out[axis][1].append(field)
    return out


def _coil_report(fits: list[AxisFit], readings: Path, node: str, out: Path | None, as_json: bool) -> None:
    summary = ", ".join(f"{f.axis} {f.mT_per_A:.4f} +- {f.mT_per_A_std:.4f} mT/A" for f in fits)
    fragment = write_fragment(out, f"swarmbus calibrate coil {readings}", summary, node,
                              {"coil_mT_per_A": [round(f.mT_per_A, 6) for f in fits]})
    if as_json:
        typer.echo(json.dumps({"axes": [f.__dict__ for f in fits], "fragment": str(out) if out else None}))
        return
    table = Table(title=f"coil calibration from {readings}")
    for col in ("axis", "mT per A", "offset mT", "nonlinearity", "readings"):
        table.add_column(col, justify="left" if col == "axis" else "right")
    for f in fits:
        table.add_row(f.axis, f"{f.mT_per_A:.4f} +- {f.mT_per_A_std:.4f}", f"{f.offset_mT:+.3f}",
                      f"{f.nonlinearity_pct:.2f} %", str(f.readings))
    console = Console()
    console.print(table)
    for f in fits:
        if f.nonlinearity_pct > 2.0:
            console.print(f"[yellow]axis {f.axis}: {f.nonlinearity_pct:.1f} % from a straight line: the coil or its "
                          f"amplifier saturates, or the probe moved; keep max_current_A in the linear range.[/yellow]")
        if abs(f.offset_mT) > OFFSET_WARN_MT:
            console.print(f"[yellow]axis {f.axis}: {f.offset_mT:+.3f} mT at 0 A: a background field (the earth's is "
                          f"about 0.05 mT) or the probe's zero; zero the gaussmeter and repeat.[/yellow]")
    typer.echo(fragment if out is None else f"wrote {out}")


@calibrate_app.command("coil")
def coil(readings: Path = typer.Argument(..., help="CSV of gaussmeter readings (axis,current_A,field_mT); with "
                                                   "--guided, where to write them."),
         guided: Path = typer.Option(None, "--guided", help="Step the currents through this profile's coil driver "
                                                            "and ask for each reading."),
         currents: str = typer.Option("-4,-2,0,2,4", "--currents", help="--guided: currents in A, per axis."),
         node: str = typer.Option("coil", "--node", help="The coil node whose coil_mT_per_A is set (and driven)."),
         out: Path = typer.Option(None, "--out", help="Write the profile fragment here."),
         as_json: bool = typer.Option(False, "--json", help="Print the result as JSON.")) -> None:
    """Fit each coil axis' field per ampere, offset and nonlinearity from gaussmeter readings."""
    if guided is not None:
        guided_readings(guided, node, parse_currents(currents), readings)
    data = read_readings(readings)
    missing = [a for a in AXES if not data[a][0]]
    if missing:
        raise SwarmbusError(f"{readings}: no readings for axis {', '.join(missing)}; the coil needs all three.")
    _coil_report([coil_fit(*data[a], a) for a in AXES], readings, node, out, as_json)


def parse_currents(text: str) -> list[float]:
    """``--currents`` as finite amperes."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if len(values) < 3 or not all(math.isfinite(v) for v in values):
        raise SwarmbusError(f"--currents {text!r}: give at least three finite currents in A, e.g. -4,-2,0,2,4.")
    return values


def guided_readings(profile_path: Path, node: str, currents: list[float], out: Path) -> None:
    """Hold each current on each axis through the profile's coil driver and ask the person for the reading."""
    from swarmbus.contract.params import build_params
    from swarmbus.contract.testing import LocalNode

    profile = load_profile(profile_path)
    if node not in profile.nodes:
        raise SwarmbusError(f"{profile_path}: no node {node!r} to drive; name the coil's node with --node.")
    spec = profile.nodes[node]
    cls = registry().plugin(spec.plugin).cls
    driver = cls(build_params(cls, spec.params, where=f"{profile_path}: key 'nodes.{node}.params"),
                 LocalNode(name=node, rig=profile.rig))
    if not isinstance(driver, CurrentHolder):
        raise SwarmbusError(f"{profile_path}: node {node!r} runs plugin {spec.plugin!r}, which cannot hold fixed "
                            f"currents (swarmbus.contract.actuation.CurrentHolder).")
    console = Console()
    console.print(f"Guided coil calibration through node {node!r} ({spec.plugin}, backend "
                  f"{getattr(driver.params, 'backend', '?')}): each axis in turn holds {currents} A. Place the "
                  f"gaussmeter's probe at the arena's centre, along the axis asked for, and type its reading in mT.")
    rows = []
    driver.start()
    try:
        for i, axis in enumerate(AXES):
            for current in currents:
                applied = driver.hold_currents([current if k == i else 0.0 for k in range(3)])
                reading = typer.prompt(f"{axis} axis at {applied[i]:+.3f} A: field along {axis} in mT", type=float)
                rows.append({"axis": axis, "current_A": applied[i], "field_mT": reading})
    finally:
        driver.close()  # the currents go to zero whatever happened
    with out.open("w", newline="") as f:
        writer = csv.DictWriter(f, ["axis", "current_A", "field_mT"])
        writer.writeheader()
        writer.writerows(rows)
    console.print(f"wrote {len(rows)} readings to {out}; the coil is off.")


#: Node kinds the axes probe stands in for while it drives the swarm.
STEERING_KINDS = ("planner", "selector", "controller")
#: The part of each direction's step used for its motion: the rest is the swarm turning to the new field.
STEADY_FRACTION = 0.6


def actuator_node(profile: Any, node: str | None) -> str:
    """The node whose camera calibration ``axes`` sets: ``--node``, else the profile's one actuator."""
    reg = registry()
    actuators = [n for n, spec in profile.nodes.items() if reg.plugin(spec.plugin).kind == "actuator"]
    name = node or (actuators[0] if len(actuators) == 1 else None)
    if name is None or name not in profile.nodes:
        raise SwarmbusError(f"{profile.path}: name the actuator whose camera calibration is set with --node; "
                            f"actuator nodes: {', '.join(actuators) or 'none'}.")
    if "camera_rotation_rad" not in {p.name for p in reg.plugin(profile.nodes[name].plugin).params()}:
        raise SwarmbusError(f"{profile.path}: node {name!r} (plugin {profile.nodes[name].plugin}) has no "
                            f"camera_rotation_rad / camera_mirrored parameters to calibrate.")
    return name


def step_motions(rec: Any, probe: str, n: int) -> list[tuple[float, float, int]]:
    """Per probe direction: the swarm's velocity (vx, vy) in um/s over the steady part of its step, and how many
    detections it rests on (0 when too few were seen)."""
    import numpy as np

    drive = [(m.stamp_ns, m.data["segment"]) for m in rec.topic("command")
             if m.data.get("source") == probe and m.data["enabled"]]
    seen = np.array([(m.stamp_ns, m.data["x_um"], m.data["y_um"]) for m in rec.topic("swarm") if not m.data["lost"]])
    out = []
    for k in range(n):
        stamps = [t for t, seg in drive if seg == k]
        if len(stamps) < 2 or len(seen) == 0:
            out.append((0.0, 0.0, 0))
            continue
        t0 = stamps[0] + (1 - STEADY_FRACTION) * (stamps[-1] - stamps[0])
        part = seen[(seen[:, 0] >= t0) & (seen[:, 0] <= stamps[-1])]
        if len(part) < 3:
            out.append((0.0, 0.0, 0))
            continue
        t = (part[:, 0] - part[0, 0]) * 1e-9
        out.append((float(np.polyfit(t, part[:, 1], 1)[0]), float(np.polyfit(t, part[:, 2], 1)[0]), len(part)))
    return out


@calibrate_app.command("axes")
def axes(profile: Path = typer.Argument(..., help="The rig's profile (camera, detector and actuator run as in it)."),
         step_s: float = typer.Option(5.0, "--step-s", min=0.5, help="Seconds each field direction is held."),
         settle_s: float = typer.Option(1.0, "--settle-s", min=0.0, help="Field off before each direction (s)."),
         gamma_deg: float = typer.Option(30.0, "--gamma-deg", min=0.0, max=90.0,
                                         help="Pitch of the field while it drives (deg)."),
         node: str = typer.Option(None, "--node", help="The actuator whose camera calibration is set (default: the "
                                                       "profile's one actuator)."),
         port: int = typer.Option(None, "--port", min=1, max=65535, help="Loopback port of the hub (default 7447)."),
         out: Path = typer.Option(None, "--out", help="Write the profile fragment here."),
         as_json: bool = typer.Option(False, "--json", help="Print the result as JSON.")) -> None:
    """Drive the swarm in eight field directions, watch where it goes, and fit the rotation and mirror between
    the camera's axes and the coil's."""
    import tempfile

    from swarmbus.cli.live import monitor_for
    from swarmbus.contract.frames import compose_axes
    from swarmbus.record.mcap_file import read_recording
    from swarmbus.rig.calibration import axes_fit
    from swarmbus.runtime.host import Host

    base = load_profile(profile)
    actuator = actuator_node(base, node)
    probe_params = {"step_s": step_s, "settle_s": settle_s, "gamma_v_rad": math.radians(gamma_deg)}
    directions = [0.0, 180.0, 90.0, 270.0, 45.0, 225.0, 135.0, 315.0]
    reg = registry()
    overrides: dict[str, Any] = {"nodes": {n: {"enabled": False} for n, spec in base.nodes.items()
                                           if reg.plugin(spec.plugin).kind in STEERING_KINDS}}
    overrides["nodes"]["axes_probe"] = {"plugin": "axes_probe", "params": {**probe_params,
                                                                           "directions_deg": directions}}
    run_profile = load_profile(profile, overrides)
    duration = len(directions) * (step_s + settle_s) + 2.0
    console = Console(stderr=True)
    console.print(f"driving the swarm in {len(directions)} directions for {duration:.0f} s "
                  f"({base.clock['mode']} clock); keep it clear of the walls")
    with tempfile.TemporaryDirectory() as tmp:
        record = Path(tmp) / "axes.mcap"
        result = Host(run_profile, duration_s=duration, record=record, console=console, port=port,
                      monitor=monitor_for(console)).run()
        if result.exit_code != 0:
            raise SwarmbusError(f"the probe run failed ({result.reason}); its logs are in {result.log_dir}.")
        motions = step_motions(read_recording(record), "axes_probe", len(directions))
    seen = axes_fit([math.radians(d) for d in directions], [(vx, vy) for vx, vy, _ in motions])
    params = base.nodes[actuator].params
    applied = (float(params.get("camera_rotation_rad", 0.0)), bool(params.get("camera_mirrored", False)))
    rotation, mirrored = compose_axes(seen.rotation_rad, seen.mirrored, *applied)
    summary = (f"camera turned {math.degrees(rotation):.1f} deg{' and mirrored' if mirrored else ''} against the "
               f"coil (residual {math.degrees(seen.residual_rad):.1f} deg over {seen.directions} directions)")
    fragment = write_fragment(out, f"swarmbus calibrate axes {profile}", summary, actuator,
                              {"camera_rotation_rad": round(rotation, 5), "camera_mirrored": mirrored})
    if as_json:
        typer.echo(json.dumps({"camera_rotation_rad": rotation, "camera_mirrored": mirrored,
                               "residual_rad": seen.residual_rad, "seen_rotation_rad": seen.rotation_rad,
                               "seen_mirrored": seen.mirrored, "directions": seen.directions,
                               "motions_um_s": [[vx, vy] for vx, vy, _ in motions],
                               "fragment": str(out) if out else None}))
        return
    table = Table(title="where each field direction moved the swarm")
    for col in ("commanded", "seen", "speed", "detections"):
        table.add_column(col, justify="right")
    for d, (vx, vy, n) in zip(directions, motions, strict=True):
        table.add_row(f"{d:.0f} deg", f"{math.degrees(math.atan2(vy, vx)):.1f} deg" if n else "-",
                      f"{math.hypot(vx, vy):.1f} um/s" if n else "-", str(n))
    Console().print(table)
    Console().print(f"[bold]{summary}[/bold]")
    if seen.residual_rad > math.radians(15):
        Console().print("[yellow]the directions scatter by more than 15 deg: the swarm may have touched a wall or "
                        "turned slowly; repeat with a longer --step-s, away from the walls.[/yellow]")
    typer.echo(fragment if out is None else f"wrote {out}")


def register(app: typer.Typer) -> None:
    app.add_typer(calibrate_app, name="calibrate")
