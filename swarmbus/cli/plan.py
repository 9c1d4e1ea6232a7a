"""``swarmbus plan``: one planning query in a world, printed as a summary or as JSON."""

from __future__ import annotations

import json
import math
import tomllib
from typing import Any

import typer

from swarmbus.cli.options import finite
from swarmbus.config.world import World
from swarmbus.config.world_source import open_world
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.params import build_params
from swarmbus.contract.planning import query_planner


def parse_point(text: str, option: str, world: World | None = None) -> tuple[float, float]:
    """``"X,Y"`` in micrometres as a pair of finite floats, inside ``world`` when one is given."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise SwarmbusError(f"{option} {text!r}: expected X,Y in micrometres, e.g. {option} 300,300.") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise SwarmbusError(f"{option} {text!r}: both coordinates must be finite numbers of micrometres "
                            f"(NaN and infinity are refused).")
    if world is not None and not (0 <= x <= world.width_um and 0 <= y <= world.height_um):
        raise SwarmbusError(f"{option} {text!r} lies outside the world {world.name!r}: a point must lie inside "
                            f"0..{world.width_um:g} x 0..{world.height_um:g} um.")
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


def planner_class(name: str) -> type:
    """The registered planner plugin called ``name``."""
    from swarmbus.config.registry import registry, unknown_name_message

    planners = {n: p.cls for n, p in registry().plugins.items() if p.kind == "planner"}
    if name not in planners:
        raise SwarmbusError(f"--planner: {unknown_name_message('planner', name, sorted(planners))}")
    cls = planners[name]
    if query_planner(cls) is None:
        raise SwarmbusError(f"--planner {name!r}: this planner plugin offers no single-query interface "
                            f"(plan_once, see swarmbus.contract.planning); it only runs as a node.")
    return cls


def run_plan(world: str, start: str, goal: str, planner: str, swarm_length_um: float, params: list[str],
             seed: int) -> dict[str, Any]:
    """Plan once through the planner's single-query interface and return the JSON fields."""
    cls = planner_class(planner)
    values = build_params(cls, parse_param_values(params), where=f"--planner {planner}: parameter 'params")
    w = open_world(world)
    out = cls.plan_once(values, w, parse_point(start, "--start", w), parse_point(goal, "--goal", w),
                        swarm_length_um, seed)
    if not out.success and not out.reason:
        out.reason = f"{planner} found no path and gave no reason"
    return {**out.to_json(), "planner": planner}


def register(app: typer.Typer) -> None:
    @app.command("plan")
    def plan(
        world: str = typer.Option(..., "--world", help="World TOML file or builtin world name (maze-default)."),
        start: str = typer.Option(..., "--start", help="Start X,Y in um."),
        goal: str = typer.Option(..., "--goal", help="Goal X,Y in um."),
        planner: str = typer.Option("orrt_star", "--planner", help="Planner plugin (orrt_star, rrt_star, ompl, "
                                                                      "visgraph, ...)."),
        swarm_length_um: float = typer.Option(200.0, "--swarm-length-um",
                                              help="Swarm length l_s in um (default: the simulator's 200 um); "
                                                   "the buffer is c_h * l_s / 2; 0 plans without a buffer.",
                                              callback=finite("--swarm-length-um", ge=0.0)),
        param: list[str] = typer.Option([], "--param", help="Planner parameter KEY=VALUE (repeatable)."),
        seed: int = typer.Option(0, "--seed", help="Random seed of the query."),
        as_json: bool = typer.Option(False, "--json", help="Print the result as JSON."),
    ) -> None:
        """Plan one path from START to GOAL in a world and print its length, time and clearance.

        Exit code 0 when a path was found, 1 when not (the reason is printed, and is in the JSON), 2 for bad
        input (a point outside the world, an unknown planner or parameter)."""
        result = run_plan(world, start, goal, planner, swarm_length_um, param, seed)
        if as_json:
            typer.echo(json.dumps(result))
        else:
            from rich.console import Console
            from rich.markup import escape

            status = "[green]found[/green]" if result["success"] else "[red]no path[/red]"
            why = "" if result["success"] else f": {escape(result['reason'])}"
            Console().print(f"{planner}: {status}, length {result['length_um']:.1f} um, {len(result['path'])} "
                            f"points, {result['time_s'] * 1000:.1f} ms, min clearance "
                            f"{result['min_clearance_um']:.1f} um (buffer {result['sigma_h_um']:.1f} um){why}")
        if not result["success"]:
            raise typer.Exit(1)
