"""The builtin worlds: micromazes shipped as TOML files beside this module, registered by file name.

``maze-default`` (5 x 5 cells, 500 um corridors, turns, a loop and dead ends, in the spirit of the paper's
Fig. 5 and Fig. 8), ``maze-easy`` (650 um corridors, few walls, a triangular pillar), ``maze-hard``
(400 um corridors, a winding perfect maze) and ``open`` (free space for path following). Every arena is
3000 x 3000 um with a suggested ``start_um``. Seeded generators (:mod:`.generate`: maze, rooms, comb, spiral,
polygons) are registered through ``register_world_generators`` for ``swarmbus world generate`` and the
benchmark corpus.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

from swarmbus.config.world import World, builtin_world
from swarmbus.contract.hookspecs import hookimpl

WORLD_DIR = Path(__file__).parent


def world_files() -> dict[str, Path]:
    """Builtin world names and their TOML files."""
    return {p.stem: p for p in sorted(WORLD_DIR.glob("*.toml"))}


@hookimpl
def register_worlds(register: Callable[[str, Callable[[], World]], None]) -> None:
    for name, path in world_files().items():
        register(name, functools.partial(builtin_world, str(path)))


@hookimpl
def register_world_generators(register: Callable[[str, Callable[[int, tuple[float, float]], World]], None]) -> None:
    from .generate import GENERATORS, generate

    for kind in GENERATORS:
        register(kind, functools.partial(generate, kind))
