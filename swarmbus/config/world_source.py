"""Which world a profile's ``[world]`` table or a command's ``--world`` names: a registered name, a TOML file
or a maze image with its scale. The geometry itself lives in :mod:`swarmbus.config.world`."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from swarmbus.config.registry import registry
from swarmbus.config.world import World, load_world_image, load_world_toml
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
        if not (isinstance(start, list) and len(start) == 2 and all(isinstance(v, (int, float)) for v in start)):
            raise SwarmbusError(f"{where}.start_um: must be [x, y] in micrometres.")
        world = dataclasses.replace(world, start_um=(float(start[0]), float(start[1])))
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
    if "name" in spec:
        worlds = registry().worlds
        if spec["name"] not in worlds:
            raise SwarmbusError(f"{where}.name: " + unknown_name_message("world", spec["name"], sorted(worlds)))
        return worlds[spec["name"]]()
    if "file" in spec:
        return load_world_toml(base_dir / spec["file"])
    if "um_per_px" not in spec:
        raise SwarmbusError(f"{where}.um_per_px: an image world needs its scale in micrometres per pixel.")
    return load_world_image(base_dir / spec["image"], float(spec["um_per_px"]), spec.get("walls", "dark"),
                            int(spec.get("threshold", 128)))


