"""The simulated camera: frame geometry, the brightfield look the detector relies on, determinism, codecs."""

from __future__ import annotations

import numpy as np
import pytest
from swarmbus_plugins.simulator.render import Camera, RenderOptions, decode_frame, encode_frame, render_frame

from swarmbus.config.registry import registry
from swarmbus.config.world import World, rect
from swarmbus.contract.messages import Swarm, Target


def _swarm(x: float, y: float, heading: float = 0.0) -> Swarm:
    return Swarm(stamp_ns=0, x_um=x, y_um=y, heading_rad=heading, length_um=200.0)


def test_frame_images_the_whole_arena_at_the_scale():
    w = registry().worlds["maze-default"]()
    assert render_frame(w, None).shape == (600, 600)
    assert render_frame(w, None, options=RenderOptions(um_per_px=3000 / 1024)).shape == (1024, 1024)


def test_walls_are_dark_and_free_space_bright():
    w = World("w", (1000.0, 500.0), (rect(0, 0, 200, 500),))
    img = render_frame(w, None)
    assert img[:, :30].mean() < 90 and img[:, 60:].mean() > 170


def test_swarm_is_drawn_where_it_is_along_its_heading():
    w = World("open", (1000.0, 1000.0))
    img = render_frame(w, _swarm(300.0, 700.0, heading=0.0), options=RenderOptions(noise_std=0, illumination=0))
    rows, cols = np.nonzero(img < 100)
    # pixel centre convention: x = (col + 0.5) * 5, y = H - (row + 0.5) * 5
    assert (cols.mean() + 0.5) * 5 == pytest.approx(300.0, abs=3.0)
    assert 1000 - (rows.mean() + 0.5) * 5 == pytest.approx(700.0, abs=3.0)
    assert (cols.max() - cols.min() + 1) * 5 == pytest.approx(200.0, abs=15.0)  # long along x
    assert (rows.max() - rows.min() + 1) * 5 == pytest.approx(60.0, abs=15.0)
    vertical = render_frame(w, _swarm(300.0, 700.0, heading=np.pi / 2), options=RenderOptions(noise_std=0))
    rows, cols = np.nonzero(vertical < 100)
    assert rows.max() - rows.min() > 2 * (cols.max() - cols.min())


def test_targets_are_grey_discs_and_tracked_ones_faint_rings():
    w = World("open", (1000.0, 1000.0))
    opts = RenderOptions(noise_std=0, illumination=0, blur_px=0)
    active = render_frame(w, None, [Target(id=0, x_um=500, y_um=500, radius_um=104)], opts)
    tracked = render_frame(w, None, [Target(id=0, x_um=500, y_um=500, radius_um=104, active=False)], opts)
    assert 130 <= active[99, 99] <= 170  # disc interior
    assert tracked[99, 99] > 220  # background inside a ring
    dark = np.nonzero(active < 160)  # halfway between background and rim
    assert (dark[1].max() - dark[1].min() + 1) * 5 == pytest.approx(208.0, abs=10.0)
    assert tracked.min() > 150  # never as dark as a swarm or a wall


def test_same_seed_same_frames_and_noise_varies_between_frames():
    w = registry().worlds["maze-easy"]()
    a, b = Camera(w, seed=3), Camera(w, seed=3)
    s = _swarm(800.0, 800.0)
    fa, fb = [a.render(s) for _ in range(3)], [b.render(s) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb, strict=True))
    assert not np.array_equal(fa[0], fa[1])
    assert not np.array_equal(Camera(w, seed=4).render(s), fa[0])


def test_illumination_gradient_darkens_the_bottom_right():
    w = World("open", (1000.0, 1000.0))
    img = render_frame(w, None, options=RenderOptions(noise_std=0, illumination=0.3)).astype(float)
    assert img[:20, :20].mean() - img[-20:, -20:].mean() > 40


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_encode_decode_roundtrip(fmt):
    w = registry().worlds["maze-default"]()
    img = render_frame(w, _swarm(300, 300))
    data = encode_frame(img, fmt, 90)
    assert data[:2] == b"\xff\xd8" if fmt == "jpeg" else data[:4] == b"\x89PNG"
    back = decode_frame(data)
    assert back.shape == img.shape
    if fmt == "png":
        assert np.array_equal(back, img)
    else:
        assert np.abs(back.astype(int) - img).mean() < 3.0


def test_patch_rendering_equals_a_whole_frame_pass():
    """Blur and lighting redone only around the objects give exactly the whole-frame result."""
    w = registry().worlds["maze-default"]()
    cam = Camera(w, RenderOptions(noise_std=0, blur_px=1.5, illumination=0.3), seed=0)
    targets = [Target(id=0, x_um=1000, y_um=980, radius_um=104), Target(id=1, x_um=1100, y_um=1000, radius_um=104,
                                                                       active=False),
               Target(id=2, x_um=20, y_um=2990, radius_um=104)]
    img = cam.render(_swarm(1050.0, 1100.0, 0.7), targets)
    assert np.array_equal(img, cam._finish(cam._canvas))


def test_noise_is_the_saturated_sum_of_the_clean_frame_and_a_signed_noise_field():
    """The noise adds a zero-mean field of ``noise_std`` grey levels, clipped to 0..255 like a sensor."""
    w = World("w", (1000.0, 500.0), (rect(0, 0, 200, 500),))
    clean = render_frame(w, None, options=RenderOptions(noise_std=0, blur_px=0, illumination=0)).astype(int)
    clean[:10, -10:] = 255  # a saturated patch: noise can only darken it
    clean[-10:, :10] = 0  # a black one: noise can only brighten it
    cam = Camera(w, RenderOptions(noise_std=8.0, blur_px=0, illumination=0), seed=1)
    cam._sharp[:] = clean.astype(np.uint8)
    cam._lit = cam._finish(cam._sharp)
    diff = cam.render(None).astype(int) - clean
    free = diff[20:-20, 60:-20]
    assert abs(free.mean()) < 0.3 and free.std() == pytest.approx(8.0, rel=0.05)
    assert diff[:10, -10:].max() == 0 and diff[:10, -10:].min() < -10
    assert diff[-10:, :10].min() == 0 and diff[-10:, :10].max() > 10
