"""Worlds: TOML and image loaders, the raster's pixel-centre rule and clearance field, builtin worlds."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarmbus.config.registry import registry
from swarmbus.config.world import World, load_world_image, load_world_toml, rect, world_from_dict
from swarmbus.config.world_source import resolve_world
from swarmbus.contract.errors import SwarmbusError

BUILTIN = ["maze-default", "maze-easy", "maze-hard", "open"]


def _save_mask(world: World, um_per_px: float, path: Path) -> Path:
    occ = world.raster(um_per_px).occupancy
    cv2.imwrite(str(path), np.where(occ == 1, 0, 255).astype(np.uint8))
    return path


def test_builtin_worlds_are_registered_with_a_free_start():
    worlds = registry().worlds
    assert set(BUILTIN) <= set(worlds)
    for name in BUILTIN:
        w = worlds[name]()
        assert w.size_um == (3000.0, 3000.0)
        assert w.start_um is not None
        # the start leaves room for a 200 um swarm (contact radius 100 um)
        assert w.distance_to_walls_um(np.array(w.start_um)) >= 100.0


@pytest.mark.parametrize(("name", "widest_um"), [("maze-default", 350.0), ("maze-easy", 750.0), ("maze-hard", 280.0)])
def test_maze_corridors_fit_swarm_and_targets(name, widest_um):
    w = registry().worlds[name]()
    r = w.raster(5.0)
    free = r.occupancy == 0
    # every free pixel connects to the start (no sealed pockets) and corridors are 350-700 um wide
    n, labels = cv2.connectedComponents(free.astype(np.uint8), connectivity=4)
    col, row = np.rint(r.to_px(np.array(w.start_um))).astype(int)
    assert np.all(labels[free] == labels[row, col])
    assert 175.0 <= r.clearance_um.max() <= widest_um
    # a 208 um target fits in the corridors: there is room where clearance >= 104 um well away from the start
    assert (r.clearance_um >= 104.0).sum() > 0.3 * free.sum()


def test_raster_uses_pixel_centre_rule():
    w = World("t", (100.0, 50.0), (rect(10, 10, 25, 20),))
    occ = w.raster(5.0).occupancy
    assert occ.shape == (10, 20)
    # x in [10, 25] holds centres 12.5, 17.5, 22.5 (cols 2-4); y in [10, 20] holds 12.5, 17.5 (rows 6, 7)
    assert occ.sum() == 6
    assert occ[6:8, 2:5].all()


def test_polygon_and_rect_rasterize_the_same():
    a = World("a", (200.0, 200.0), (rect(20, 40, 120, 90),))
    b = World("b", (200.0, 200.0), (np.array([[20, 40], [120, 40], [120, 90], [70, 90], [20, 90]], float),))
    assert np.array_equal(a.raster(2.0).occupancy, b.raster(2.0).occupancy)


def test_clearance_matches_exact_distance():
    w = registry().worlds["maze-default"]()
    r = w.raster(5.0)
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 3000, size=(500, 2))
    exact = w.distance_to_walls_um(pts)
    approx = r.clearance_at(pts)
    assert np.all(np.abs(exact - approx) <= 1.5 * 5.0)


@pytest.mark.parametrize("name", BUILTIN)
def test_image_and_toml_give_the_same_raster(name, tmp_path):
    toml_world = registry().worlds[name]()
    for s in (5.0, 10.0):
        img_world = load_world_image(_save_mask(toml_world, s, tmp_path / f"{name}.png"), s)
        assert img_world.size_um == toml_world.size_um
        a, b = toml_world.raster(s), img_world.raster(s)
        assert np.array_equal(a.occupancy, b.occupancy)
        assert np.allclose(a.clearance_um, b.clearance_um)


grid_rects = st.lists(st.tuples(st.integers(0, 19), st.integers(0, 19), st.integers(1, 8), st.integers(1, 8)),
                      max_size=12)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rects=grid_rects, frame=st.booleans())
def test_image_loader_roundtrips_any_rect_maze(rects, frame, tmp_path):
    """A maze of grid-aligned walls drawn at s um/px loads back to the same raster at s and at s / 2."""
    s = 10.0
    walls = [rect(x * 15 * s / 3, y * 15 * s / 3, min((x + w) * 5 * s, 1000), min((y + h) * 5 * s, 1000))
             for x, y, w, h in rects]
    if frame:  # a frame around the maze encloses free space: the loader must not fill it
        walls += [rect(0, 0, 1000, 30), rect(0, 970, 1000, 1000), rect(0, 0, 30, 1000), rect(970, 0, 1000, 1000)]
    toml_world = World("m", (1000.0, 1000.0), tuple(walls))
    img_world = load_world_image(_save_mask(toml_world, s, tmp_path / "m.png"), s)
    for scale in (s, s / 2):
        assert np.array_equal(toml_world.raster(scale).occupancy, img_world.raster(scale).occupancy)


def test_image_loader_polygons_are_simple_and_few(tmp_path):
    w = registry().worlds["maze-hard"]()
    img_world = load_world_image(_save_mask(w, 10.0, tmp_path / "h.png"), 10.0)
    assert len(img_world.walls) <= 3 * len(w.walls)
    for poly in img_world.walls:
        import shapely

        assert shapely.Polygon(poly).is_valid


def test_image_loader_light_walls_and_errors(tmp_path):
    img = np.zeros((40, 60), np.uint8)
    img[10:20, 5:15] = 255
    cv2.imwrite(str(tmp_path / "l.png"), img)
    w = load_world_image(tmp_path / "l.png", 2.0, walls="light")
    assert w.size_um == (120.0, 80.0)
    assert w.raster(2.0).occupancy.sum() == 100
    with pytest.raises(SwarmbusError):
        load_world_image(tmp_path / "missing.png", 2.0)
    with pytest.raises(SwarmbusError):
        load_world_image(tmp_path / "l.png", 2.0, walls="grey")


def test_toml_loader_and_errors(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text('size_um = [1000, 800]\nstart_um = [100, 100]\n[[walls]]\nrect = [0, 400, 600, 450]\n'
                 '[[walls]]\npolygon = [[700, 100], [900, 100], [800, 300]]\n')
    w = load_world_toml(p)
    assert w.name == "m" and w.size_um == (1000.0, 800.0) and len(w.walls) == 2
    assert math.isclose(w.distance_to_walls_um(np.array([800.0, 50.0])), 50.0)
    for bad in ({"size_um": [0, 10]}, {"size_um": [10, 10], "walls": [{"rect": [1, 2]}]},
                {"size_um": [10, 10], "walls": [{"polygon": [[0, 0], [5, 5], [5, 0], [0, 5]]}]},
                {"size_um": [10, 10], "start_um": "x"}):
        with pytest.raises(SwarmbusError):
            world_from_dict(bad, "bad")
    with pytest.raises(SwarmbusError):
        load_world_toml(tmp_path / "nope.toml")


def test_resolve_world_name_file_image_and_start(tmp_path):
    assert resolve_world({"name": "maze-default"}, tmp_path).name == "maze-default"
    w = resolve_world({"name": "open", "start_um": [200, 300]}, tmp_path)
    assert w.start_um == (200.0, 300.0)
    assert registry().worlds["open"]().start_um == (1500.0, 1500.0)
    _save_mask(registry().worlds["maze-easy"](), 10.0, tmp_path / "e.png")
    assert resolve_world({"image": "e.png", "um_per_px": 10.0}, tmp_path).size_um == (3000.0, 3000.0)
    for bad in ({}, {"name": "nope"}, {"image": "e.png"}, {"name": "open", "colour": 1}):
        with pytest.raises(SwarmbusError):
            resolve_world(bad, tmp_path)
