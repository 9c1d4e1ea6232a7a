"""``swarmbus world list`` and ``swarmbus world show``, through the real console entry point."""

from __future__ import annotations

import json

import cv2
import numpy as np
from support.cli import swarmbus as _cli


def test_world_list_names_every_builtin_world():
    r = _cli("world", "list")
    assert r.returncode == 0, r.stderr
    for name in ("maze-default", "maze-easy", "maze-hard", "open"):
        assert name in r.stdout
    listed = {w["name"]: w for w in json.loads(_cli("world", "list", "--json", check=True).stdout)}
    assert {"maze-default", "maze-easy", "maze-hard", "open"} <= set(listed)
    assert listed["maze-default"]["size_um"] == [3000.0, 3000.0] and listed["maze-default"]["walls"] == 11
    assert listed["maze-default"]["start_um"] == [300.0, 300.0] and listed["open"]["walls"] == 0


def test_world_show_draws_walls_and_start_to_png(tmp_path):
    out = tmp_path / "m.png"
    r = _cli("world", "show", "maze-default", "--out", str(out), "--um-per-px", "10", "--clearance",
             "--buffer-um", "150")
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(out))
    assert img.shape == (300, 300, 3)
    # the wall rect [0, 550, 1250, 650] is dark; the start (300, 300) is green
    assert img[240, 50].max() < 80
    b, g, rr = img[270, 30].astype(int)
    assert g > 140 and g > b + 60 and g > rr + 60


def test_world_show_reads_toml_and_image_files(tmp_path):
    toml = tmp_path / "w.toml"
    toml.write_text('size_um = [1000, 500]\n[[walls]]\nrect = [400, 0, 500, 300]\n')
    assert _cli("world", "show", str(toml), "--out", str(tmp_path / "a.png")).returncode == 0
    mask = np.full((50, 100), 255, np.uint8)
    mask[20:50, 40:50] = 0
    cv2.imwrite(str(tmp_path / "maze.png"), mask)
    r = _cli("world", "show", str(tmp_path / "maze.png"), "--image-um-per-px", "10", "--out", str(tmp_path / "b.png"))
    assert r.returncode == 0, r.stderr
    a, b = cv2.imread(str(tmp_path / "a.png")), cv2.imread(str(tmp_path / "b.png"))
    assert a.shape == b.shape == (100, 200, 3)
    assert np.array_equal(a[:, :, 0] < 100, b[:, :, 0] < 100)  # the same walls either way


def test_world_show_errors_are_one_paragraph(tmp_path):
    r = _cli("world", "show", "maze-defualt")
    assert r.returncode == 2 and 'Did you mean "maze-default"' in r.stderr and "Traceback" not in r.stderr
    r = _cli("world", "show", str(tmp_path / "x.png"))
    assert r.returncode == 2 and "--image-um-per-px" in r.stderr
