"""The world generators: the fixed-seed corpus is the same every time, every world in it is solvable, and
``swarmbus world generate`` writes a TOML file that loads back as the same world."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from swarmbus.analysis.planner_bench import CORPUS_SEEDS, CORPUS_SIZE_UM, resolve_worlds
from swarmbus.cli.world import world_toml
from swarmbus.config.registry import registry
from swarmbus.config.world import load_world_toml
from swarmbus.contract.params import build_params

KINDS = ("maze", "rooms", "comb", "spiral", "polygons")


def test_every_kind_is_registered_and_the_corpus_is_deterministic() -> None:
    gens = registry().world_generators
    assert set(KINDS) <= set(gens)
    for kind in KINDS:
        for seed in CORPUS_SEEDS:
            a, b = gens[kind](seed, CORPUS_SIZE_UM), gens[kind](seed, CORPUS_SIZE_UM)
            assert world_toml(a) == world_toml(b) and len(a.walls) > 0
        assert world_toml(gens[kind](1, CORPUS_SIZE_UM)) != world_toml(gens[kind](2, CORPUS_SIZE_UM))
    cases = resolve_worlds(["corpus"])
    assert {c.family for c in cases} >= set(KINDS) and len(cases) >= len(KINDS) * len(CORPUS_SEEDS)


@pytest.mark.parametrize("kind", KINDS)
def test_every_corpus_world_is_solvable(kind: str) -> None:
    """From the suggested start, the exact planner reaches far points in every part of the world with the
    buffer of a 200 um swarm at c_h = 1.75 (175 um)."""
    visgraph = registry().plugin("visgraph").cls
    params = build_params(visgraph, {"c_h": 1.75}, where="visgraph")
    for seed in CORPUS_SEEDS:
        world = registry().world_generators[kind](seed, CORPUS_SIZE_UM)
        rng = np.random.default_rng(seed)
        pts = rng.uniform(0, CORPUS_SIZE_UM[0], size=(400, 2))
        pts = pts[world.distance_to_walls_um(pts) >= 176.0]
        far = pts[np.argsort(-np.linalg.norm(pts - world.start_um, axis=1))][:6]
        assert len(far) == 6
        for goal in far:
            res = visgraph.plan_once(params, world, world.start_um, tuple(goal), 200.0, 0)
            assert res.success, f"{world.name}: no path from {world.start_um} to {tuple(goal)}"
            assert res.min_clearance_um >= 175.0 - 1e-6


def test_world_generate_writes_a_toml_that_loads_back(tmp_path: Path) -> None:
    out = tmp_path / "rooms.toml"
    res = run_cli("world", "generate", "--kind", "rooms", "--seed", "4", "--size", "3000,2000", "--out", str(out))
    assert res.returncode == 0, res.stderr
    world = load_world_toml(out)
    again = registry().world_generators["rooms"](4, (3000.0, 2000.0))
    assert world.size_um == (3000.0, 2000.0) and len(world.walls) == len(again.walls)
    assert all(np.allclose(a, b, atol=1e-3) for a, b in zip(world.walls, again.walls, strict=True))
    bad = run_cli("world", "generate", "--kind", "roms", "--out", str(tmp_path / "x.toml"))
    assert bad.returncode != 0 and "Did you mean" in bad.stderr and "Traceback" not in bad.stderr
    small = run_cli("world", "generate", "--kind", "maze", "--size", "500,500", "--out", str(tmp_path / "y.toml"))
    assert small.returncode != 0 and "1350 um" in small.stderr and not (tmp_path / "y.toml").exists()
