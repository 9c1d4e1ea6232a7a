"""Which world a profile's ``[world]`` table or a command's ``--world`` names: a registered name, a TOML file
or a maze image with its scale. The geometry itself lives in :mod:`swarmbus.config.world`."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from swarmbus.config.registry import registry
from swarmbus.config.world import World, load_world_image, load_world_toml, start_problem
from swarmbus.contract.errors import SwarmbusError, unknown_name_message

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def open_world(spec: str, image_um_per_px: float | None = None, walls: str = "dark") -> World:
    """A world from a registered name, a TOML file or a maze image (which needs its scale)."""
    path = Path(spec)
    if path.suffix.lower() == ".toml":
        return load_world_toml(path)
    if path.suffix.lower() in IMAGE_SUFFIXES:
        if image_um_per_px is None:
            raise SwarmbusError(f"{path}: an image world needs its scale; pass --image-um-per-px "
                                f"(micrometres per pixel of the image).")
        return load_world_image(path, image_um_per_px, walls)
    worlds = registry().worlds
    if spec not in worlds:
        raise SwarmbusError(unknown_name_message("world", spec, sorted(worlds))
                            + " A file ends in .toml or an image suffix (.png, .jpg, ...).")
    return worlds[spec]()


def resolve_world(spec: dict[str, Any], base_dir: Path, where: str = "[world]") -> World:
    """The world a profile's ``[world]`` table names: ``name``, ``file`` (TOML) or ``image`` with ``um_per_px``.

    Optional keys: ``walls = "dark"|"light"`` and ``threshold`` for an image, and ``start_um = [x, y]``, which
    overrides the world's suggested swarm start.
    """
    world = _resolve_world(spec, base_dir, where)
    if "start_um" in spec:
        start = spec["start_um"]
        if not (isinstance(start, list) and len(start) == 2
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in start)):
            raise SwarmbusError(f"{where}.start_um: is {start!r}; it must be [x, y] in micrometres, finite numbers.")
        world = dataclasses.replace(world, start_um=(float(start[0]), float(start[1])))
        problem = start_problem(world, world.start_um)
        if problem:
            raise SwarmbusError(f"{where}.start_um: {problem}")
    return world


def _resolve_world(spec: dict[str, Any], base_dir: Path, where: str) -> World:

    unknown = set(spec) - {"name", "file", "image", "um_per_px", "walls", "threshold", "start_um"}
    if unknown:
        raise SwarmbusError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: name, file, image, um_per_px, "
                            f"walls, threshold, start_um.")
    keys = {"name", "file", "image"} & set(spec)
    if len(keys) != 1:
        raise SwarmbusError(f"{where}: give exactly one of name = \"...\" (a registered world), file = \"maze.toml\" "
                            f"or image = \"maze.png\" with um_per_px; found {sorted(keys) or 'none'}.")
    source = next(iter(keys))
    if not isinstance(spec[source], str) or not spec[source]:
        what = "a registered world name" if source == "name" else "a file name relative to the profile"
        raise SwarmbusError(f"{where}.{source}: is {spec[source]!r}; it must be {what} (a string).")
    if "name" in spec:
        worlds = registry().worlds
        if spec["name"] not in worlds:
            raise SwarmbusError(f"{where}.name: " + unknown_name_message("world", spec["name"], sorted(worlds)))
        return worlds[spec["name"]]()
    if "file" in spec:
        try:
            return load_world_toml(base_dir / spec["file"])
        except SwarmbusError as exc:
            raise SwarmbusError(f"{where}.file = {spec['file']!r}: {exc}") from None
    if "um_per_px" not in spec:
        raise SwarmbusError(f"{where}.um_per_px: an image world needs its scale in micrometres per pixel.")
    scale = spec["um_per_px"]
    if isinstance(scale, bool) or not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0):
        raise SwarmbusError(f"{where}.um_per_px: is {scale!r}; it must be a positive finite number of micrometres "
                            f"per image pixel, e.g. um_per_px = 5.0.")
    walls = spec.get("walls", "dark")
    if walls not in ("dark", "light"):
        raise SwarmbusError(f"{where}.walls: is {walls!r}; allowed: \"dark\" (walls are the dark pixels) or "
                            f"\"light\".")
    threshold = spec.get("threshold", 128)
    if isinstance(threshold, bool) or not (isinstance(threshold, int) and 0 <= threshold <= 255):
        raise SwarmbusError(f"{where}.threshold: is {threshold!r}; it must be a whole grey level from 0 to 255.")
    return load_world_image(base_dir / spec["image"], float(scale), walls, threshold)


