"""``swarmbus plan``: one planning query in a world, printed as a summary or as JSON."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

import typer

from swarmbus.errors import SwarmbusError


def parse_point(text: str, option: str) -> tuple[float, float]:
    """``"X,Y"`` in micrometres as a pair of floats."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise SwarmbusError(f"{option} {text!r}: expected X,Y in micrometres, e.g. {option} 300,300.") from None
    return x, y


def parse_param_values(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` items as a table; values are TOML literals (numbers, true/false, "strings") or bare words."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise SwarmbusError(f"--param {item!r}: expected KEY=VALUE, e.g. --param K=500.")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value.strip()
    return out


def load_world(spec: str) -> Any:
    """A world from a TOML file path or a registered world name."""
    from swarmbus.registry import registry, unknown_name_message
    from swarmbus.world import load_world_toml

    path = Path(spec)
    if path.suffix == ".toml" or path.exists():
        return load_world_toml(path)
    worlds = registry().worlds
    if spec not in worlds:
        raise SwarmbusError(f"--world {spec!r}: not a TOML file, and " + unknown_name_message("world", spec,
                                                                                           sorted(worlds)))
    return worlds[spec]()


def planner_class(name: str) -> type:
    """The registered planner plugin called ``name``."""
    from swarmbus.registry import registry, unknown_name_message

    planners = {n: p.cls for n, p in registry().plugins.items() if p.kind == "planner"}
    if name not in planners:
        raise SwarmbusError(f"--planner: {unknown_name_message('planner', name, sorted(planners))}")
    cls = planners[name]
    if not hasattr(cls, "plan_query"):
        raise SwarmbusError(f"--planner {name!r}: this planner plugin offers no single-query interface "
                            f"(plan_query); it only runs as a node.")
    return cls


def run_plan(world: str, start: str, goal: str, planner: str, swarm_length_um: float, params: list[str],
             seed: int) -> dict[str, Any]:
    """Plan once and return the JSON fields (also used by tests and scripts)."""
    from swarmbus_plugins.planners.geometry import Workspace

    from swarmbus.profile import build_params

    cls = planner_class(planner)
    values = build_params(cls, parse_param_values(params), where=f"--planner {planner}: parameter 'params")
    w = load_world(world)
    out = cls.plan_query(values, Workspace.from_world(w), parse_point(start, "--start"),
                         parse_point(goal, "--goal"), swarm_length_um, seed)
    result = out.to_json()
    result.update(planner=planner, sigma_h_um=out.sigma_um, tree_size=out.tree_size)
    return result


def register(app: typer.Typer) -> None:
    @app.command("plan")
    def plan(
        world: str = typer.Option(..., "--world", help="World TOML file or builtin world name (maze-default)."),
        start: str = typer.Option(..., "--start", help="Start X,Y in um."),
        goal: str = typer.Option(..., "--goal", help="Goal X,Y in um."),
        planner: str = typer.Option("orrt_star", "--planner", help="Planner plugin (orrt_star, rrt_star, ompl, "
                                                                      "visgraph, ...)."),
        swarm_length_um: float = typer.Option(200.0, "--swarm-length-um", min=0.0,
                                              help="Swarm length l_s in um (default: the simulator's 200 um); "
                                                   "the buffer is c_h * l_s / 2; 0 plans without a buffer."),
        param: list[str] = typer.Option([], "--param", help="Planner parameter KEY=VALUE (repeatable)."),
        seed: int = typer.Option(0, "--seed", help="Random seed of the query."),
        as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    ) -> None:
        """Plan one path from START to GOAL in a world and print its length, time and clearance."""
        result = run_plan(world, start, goal, planner, swarm_length_um, param, seed)
        if as_json:
            typer.echo(json.dumps(result))
            return
        from rich.console import Console

        status = "[green]found[/green]" if result["success"] else "[red]no path[/red]"
        Console().print(f"{planner}: {status}, length {result['length_um']:.1f} um, {len(result['path'])} "
                        f"points, {result['time_s'] * 1000:.1f} ms, min clearance {result['min_clearance_um']:.1f} "
                        f"um (buffer {result['sigma_h_um']:.1f} um)")
        if not result["success"]:
            raise typer.Exit(1)
