"""``swarmbus world list``, ``swarmbus world show W`` and ``swarmbus world generate``: the registered worlds, a
world drawn to PNG, and a seeded world from a registered generator written as TOML."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from swarmbus.cli.options import finite
from swarmbus.config.world import World
from swarmbus.config.world_source import open_world
from swarmbus.contract.errors import SwarmbusError


def draw_world(world: World, um_per_px: float = 5.0, clearance: bool = False, buffer_um: float = 0.0,
               scale_bar_um: float = 500.0) -> np.ndarray:
    """A BGR picture of the world: free space white (or shaded by clearance), walls dark, the start green.

    ``buffer_um`` > 0 tints the free space closer than that to a wall (a planner's collision buffer).
    """
    r = world.raster(um_per_px)
    occ = r.occupancy == 1
    img = np.full((*occ.shape, 3), 255, np.uint8)
    if clearance:
        top = float(r.clearance_um.max()) or 1.0
        shade = cv2.applyColorMap((255 * r.clearance_um / top).astype(np.uint8), cv2.COLORMAP_BONE)
        img = cv2.addWeighted(img, 0.35, shade, 0.65, 0)
    if buffer_um > 0:
        near = (~occ) & (r.clearance_um < buffer_um)
        img[near] = (0.6 * img[near] + 0.4 * np.array([230, 160, 60])).astype(np.uint8)  # blue tint
    img[occ] = (60, 60, 60)

    def px(x: float, y: float) -> tuple[int, int]:
        col, row = r.to_px(np.array([x, y]))
        return int(round(col)), int(round(row))

    dot = max(3, int(round(40.0 / um_per_px)))
    for t in world.targets_um:
        cv2.circle(img, px(*t), max(3, int(round(104.0 / um_per_px))), (40, 40, 200), 2, cv2.LINE_AA)
    if world.start_um is not None:
        cv2.circle(img, px(*world.start_um), dot, (40, 170, 40), -1, cv2.LINE_AA)
    if scale_bar_um > 0:
        rows, cols = occ.shape
        length = int(round(scale_bar_um / um_per_px))
        if length < cols // 2:
            x0, y0 = cols - length - 12, rows - 14
            cv2.rectangle(img, (x0 - 4, y0 - 18), (x0 + length + 4, y0 + 8), (255, 255, 255), -1)
            cv2.line(img, (x0, y0), (x0 + length, y0), (0, 0, 0), 3)
            cv2.putText(img, f"{scale_bar_um:g} um", (x0, y0 - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                        cv2.LINE_AA)
    return img


def world_toml(world: World) -> str:
    """The world in the TOML layout that ``load_world_toml`` reads (walls as polygons)."""
    data = world.to_dict()

    def num(v: float) -> str:
        return f"{float(v):.3f}".rstrip("0").rstrip(".")

    def pair(p: list[float] | tuple[float, ...]) -> str:
        return f"[{num(p[0])}, {num(p[1])}]"

    lines = [f"# {world.source or world.name}", f'name = "{world.name}"', f"size_um = {pair(data['size_um'])}"]
    if "start_um" in data:
        lines.append(f"start_um = {pair(data['start_um'])}")
    for wall in data["walls"]:
        lines += ["", "[[walls]]", "polygon = [" + ", ".join(pair(p) for p in wall["polygon"]) + "]"]
    return "\n".join(lines) + "\n"


def parse_size(text: str) -> tuple[float, float]:
    """``W,H`` in micrometres."""
    try:
        w, h = (float(v) for v in text.split(","))
    except ValueError:
        raise SwarmbusError(f"--size {text!r}: expected W,H in micrometres, e.g. --size 2500,2500.") from None
    if not (w > 0 and h > 0):
        raise SwarmbusError(f"--size {text!r}: width and height must be positive.")
    return w, h


def register(app: typer.Typer) -> None:
    world_app = typer.Typer(no_args_is_help=True,
                            help="Worlds (micromazes): list them, draw one to PNG, generate one from a seed.")
    app.add_typer(world_app, name="world")

    @world_app.command("list")
    def list_worlds(as_json: Annotated[bool, typer.Option("--json", help="Print the list as JSON.")] = False) -> None:
        """List the registered worlds with their size, wall count and start."""
        from swarmbus.config.registry import registry

        table = Table("world", "size (um)", "walls", "start (um)", "widest free disc (um)")
        rows = []
        for name, factory in sorted(registry().worlds.items()):
            w = factory()
            start = "-" if w.start_um is None else f"{w.start_um[0]:g}, {w.start_um[1]:g}"
            widest = 2 * float(w.raster(10.0).clearance_um.max())
            table.add_row(name, f"{w.width_um:g} x {w.height_um:g}", str(len(w.walls)), start, f"{widest:.0f}")
            rows.append({"name": name, "size_um": [w.width_um, w.height_um], "walls": len(w.walls),
                         "start_um": None if w.start_um is None else list(w.start_um), "widest_free_disc_um": widest})
        if as_json:
            from swarmbus.cli import print_json

            print_json(rows)
            return
        Console().print(table)
        kinds = sorted(registry().world_generators)
        if kinds:
            Console().print(f"generators (swarmbus world generate --kind KIND --seed N): {', '.join(kinds)}")

    @world_app.command("generate")
    def generate(
        kind: Annotated[str, typer.Option("--kind", help="Generator: maze, rooms, comb, spiral, polygons, or one "
                                                         "a plugin registers.")],
        seed: Annotated[int, typer.Option("--seed", help="Seed; the same seed and size give the same world.")] = 1,
        size: Annotated[str, typer.Option("--size", help="Arena W,H in um.")] = "2500,2500",
        out: Annotated[Path | None, typer.Option("--out", "-o", help="TOML to write; default gen-KIND-SEED.toml.")]
        = None,
    ) -> None:
        """Draw a world from a registered generator (hook register_world_generators) and write it as TOML."""
        from swarmbus.config.registry import registry
        from swarmbus.contract.errors import unknown_name_message

        gens = registry().world_generators
        if kind not in gens:
            raise SwarmbusError(f"--kind: {unknown_name_message('world generator', kind, sorted(gens))}")
        try:
            w = gens[kind](seed, parse_size(size))
        except ValueError as exc:
            raise SwarmbusError(f"--kind {kind} --size {size}: {exc}.") from None
        target = out or Path(f"{w.name}.toml")
        try:
            target.write_text(world_toml(w))
        except OSError as exc:
            raise SwarmbusError(f"{target}: could not write the world: {exc.strerror}.") from None
        typer.echo(f"{target}: {w.name}, {w.width_um:g} x {w.height_um:g} um, {len(w.walls)} walls")

    @world_app.command("show")
    def show(world: Annotated[str, typer.Argument(help="A registered world name, a TOML file or a maze image.")],
             out: Annotated[Path | None, typer.Option("--out", "-o", help="PNG to write; default <world>.png.")] = None,
             um_per_px: Annotated[float, typer.Option("--um-per-px", help="Scale of the picture (um/px).",
                                                       callback=finite("--um-per-px", gt=0.0))] = 5.0,
             clearance: Annotated[bool, typer.Option("--clearance", help="Shade free space by clearance.")] = False,
             buffer_um: Annotated[float, typer.Option("--buffer-um", help="Tint free space this near a wall.",
                                                       callback=finite("--buffer-um", ge=0.0))] = 0.0,
             image_um_per_px: Annotated[float | None, typer.Option(
                 "--image-um-per-px", help="Scale of an image world (um per image pixel).",
                 callback=finite("--image-um-per-px", gt=0.0))] = None,
             walls: Annotated[str, typer.Option("--walls", help="Walls of an image world: dark or light.")] = "dark",
             ) -> None:
        """Draw a world (walls, start, optionally its clearance field) to a PNG."""
        if not um_per_px > 0:
            raise SwarmbusError(f"--um-per-px must be positive, not {um_per_px}.")
        w = open_world(world, image_um_per_px, walls)
        target = out or Path(f"{w.name}.png")
        img = draw_world(w, um_per_px, clearance, buffer_um)
        if not cv2.imwrite(str(target), img):
            raise SwarmbusError(f"{target}: could not write the PNG (does the folder exist?).")
        typer.echo(f"{target}: {w.name}, {w.width_um:g} x {w.height_um:g} um, {len(w.walls)} walls, "
                   f"{img.shape[1]} x {img.shape[0]} px at {um_per_px:g} um/px")
