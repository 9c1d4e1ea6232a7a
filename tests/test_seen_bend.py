"""The fit's view of a bent ribbon's centre is what the blob detector finds on the simulator's frames: the
camera's gain (plugins/simulator/seen_bend.py) replaces the centre line's mean, which a wide ribbon's dark
area shows only part of. Its axis is seen along the middle of its arc, which the end exchange shifts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from swarmbus_plugins.detectors.blob import BlobDetector, vision_config
from swarmbus_plugins.detectors.vision import analyse
from swarmbus_plugins.simulator.fitter import base_simulator, fit_options
from swarmbus_plugins.simulator.identify import seen_axis_variance, seen_offset
from swarmbus_plugins.simulator.physics import RibbonShape
from swarmbus_plugins.simulator.render import Camera, RenderOptions
from swarmbus_plugins.simulator.seen_bend import seen_bend_gain

from swarmbus.config.profile import load_raw
from swarmbus.config.world import World
from swarmbus.contract.messages import Swarm
from swarmbus.contract.params import build_params

PROFILES = Path(__file__).resolve().parents[1] / "profiles"
LENGTH = 196.0


def _detected_lateral(camera: Camera, kappa: float, heading: float) -> float:
    """The detected centre's offset (um) to the left of ``heading`` for a ribbon of bend ``kappa``, drawn with
    the camera's noise."""
    side = camera.world.width_um
    pose = Swarm(stamp_ns=0, x_um=0.5 * side + 1.1, y_um=0.5 * side - 2.3, heading_rad=heading, length_um=LENGTH)
    vision = vision_config(build_params(BlobDetector, {}, where="blob"), camera.options.um_per_px)
    blob = analyse(camera.render(pose, [], RibbonShape(curvature_per_um=kappa)), vision).swarm
    upp = camera.options.um_per_px
    dx, dy = (blob.col + 0.5) * upp - pose.x_um, side - (blob.row + 0.5) * upp - pose.y_um
    return -dx * math.sin(heading) + dy * math.cos(heading)


@pytest.mark.parametrize("width_um", [60.0, 24.0])
def test_the_seen_offset_with_the_cameras_gain_is_where_the_detector_sees_the_centre(width_um):
    # bends and headings the gain was not measured at, in frames with the camera's noise
    render = RenderOptions(swarm_width_um=width_um)
    gain = seen_bend_gain(render, vision_config(build_params(BlobDetector, {}, where="blob"), render.um_per_px),
                          LENGTH)
    camera = Camera(World("open", (1200.0, 1200.0)), render, seed=3)
    for kappa, heading in ((0.35 * 1.5 / LENGTH, 0.3), (-0.8 * 1.5 / LENGTH, 1.9), (0.7 * 1.5 / LENGTH, 2.6)):
        seen = _detected_lateral(camera, kappa, heading)
        ox, oy = seen_offset(np.array([kappa]), np.array([heading]), LENGTH, gain)
        modelled = float(-ox[0] * math.sin(heading) + oy[0] * math.cos(heading))
        assert abs(seen - modelled) < 0.12 * abs(modelled) + 0.4
    centre_line = kappa * LENGTH ** 2 / 24.0
    if width_um == 60.0:  # the paper's wide ribbon: the centre line's mean is far off what the camera sees
        assert abs(seen - centre_line) > 0.25 * abs(centre_line)


def test_a_narrower_ribbon_shows_more_of_its_bend():
    vision = vision_config(build_params(BlobDetector, {}, where="blob"), 5.0)
    wide, narrow = (seen_bend_gain(RenderOptions(swarm_width_um=w), vision, LENGTH) for w in (60.0, 24.0))
    assert 0.4 < wide < narrow < 1.05


def test_the_fit_takes_the_gain_from_a_blob_detector_and_none_from_the_truth():
    paper = load_raw(PROFILES / "ab" / "paper-fig8-sm.toml")["nodes"]
    seen = fit_options(base_simulator(paper)[1], paper, {})
    assert seen.rendered and seen.seen_bend_gain < 0.8
    truth = {"sim": paper["sim"], "truth": {"plugin": "truth"}}
    assert fit_options(base_simulator(truth)[1], truth, {}).seen_bend_gain == 1.0


@pytest.mark.parametrize(("bend", "shift_um", "heading"), [(0.8, 10.0, 0.3), (0.8, -10.0, 0.3), (-0.5, 16.0, 1.9),
                                                          (1.0, 20.0, 2.6), (1.0, 0.0, 2.6), (0.0, 16.0, 1.0)])
def test_a_bent_ribbons_axis_is_seen_along_the_middle_of_its_shifted_arc(bend, shift_um, heading):
    """The detector's axis is the tangent at the middle of the drawn arc: off the heading by kappa * shift
    when the end exchange shifts a bent ribbon along itself, and not by either alone (seen_axis_variance)."""
    render = RenderOptions()
    camera = Camera(World("open", (1200.0, 1200.0)), render, seed=3)
    vision = vision_config(build_params(BlobDetector, {}, where="blob"), render.um_per_px)
    kappa = bend * 1.5 / LENGTH
    pose = Swarm(stamp_ns=0, x_um=601.1, y_um=597.7, heading_rad=heading, length_um=LENGTH)
    blob = analyse(camera.render(pose, [], RibbonShape(curvature_per_um=kappa, end_shift_um=shift_um)), vision).swarm
    off = math.remainder(-blob.angle_img - heading, math.pi)  # image rows grow downward
    assert abs(off - kappa * shift_um) < 0.25 * abs(kappa * shift_um) + 0.015


def test_the_seen_axis_variance_is_that_of_the_shifted_arcs_drawn():
    """seen_axis_variance against drawn end-exchange processes: the error of the seen axis at each step to the
    prediction from the window's seen start axis, carried by the model's answer to it."""
    rng = np.random.default_rng(5)
    steps_s = np.arange(1, 21) * 0.1
    tau, exchange, draws = 2.0, 8.0, 200_000
    kappa = np.array([[0.004, *np.linspace(0.004, -0.006, 20)]])
    start = np.exp(-steps_s / 0.6)[None, :]
    z0 = rng.standard_normal(draws)
    rho = np.exp(-steps_s / tau)
    z = rho[None, :] * z0[:, None] + np.sqrt(1.0 - rho ** 2)[None, :] * rng.standard_normal((draws, 20))
    error = exchange * (kappa[:, 1:] * z - start * kappa[:, :1] * z0[:, None])
    expected = seen_axis_variance(kappa, start, steps_s, exchange, tau)[0]
    assert expected == pytest.approx(np.var(error, axis=0), rel=0.03)
    assert seen_axis_variance(np.zeros((1, 21)), start, steps_s, exchange, tau) == pytest.approx(0.0)
