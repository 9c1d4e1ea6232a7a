"""How far the camera sees a bent ribbon's centre move: the fit's seen offset, measured on rendered frames.

A bent ribbon's centre line has its mean kappa L^2 / 24 inside the turn, but a blob detector takes the centre of
the dark area, which a ribbon as wide as the paper's (60 um for 196 um) weights toward its outer side and its
rounded ends, and the pixels round it further: on the paper rig's camera the detector sees 0.63 of the centre
line's offset, so a fit that assumed all of it read the heading lag at 0.27 s for 0.6 s (docs/twin.md
section 3). The gain is measured as the twin will see it: the simulator's camera draws the ribbon at bends
up to the shape's limit, the base's detector finds it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from swarmbus_plugins.detectors.vision import VisionConfig, analyse
from swarmbus_plugins.simulator.physics import RibbonShape
from swarmbus_plugins.simulator.render import Camera, RenderOptions

from swarmbus.config.world import World
from swarmbus.contract.messages import Swarm

#: Bends drawn, as fractions of the shape's limit 1.5 / L (both senses), headings over a half turn and
#: sub-pixel shifts of the centre (fractions of a pixel), so that the pixel grid averages out.
BEND_FRACTIONS = (-1.0, -0.5, 0.5, 1.0)
HEADINGS = 8
SHIFTS_PX = (0.0, 0.35, 0.7)


def seen_bend_gain(render: RenderOptions, vision: VisionConfig, length_um: float) -> float:
    """The detected centre's offset across the axis per kappa L^2 / 24 (the centre line's mean), a least-squares
    slope over ribbons of ``length_um`` drawn by a camera with ``render``'s look (without its noise and uneven
    light) and found by a detector with ``vision``'s thresholds; 1 when the detector finds none of them."""
    upp = render.um_per_px
    side = 4.0 * length_um + 40.0 * upp
    camera = Camera(World("seen bend", (side, side)), replace(render, noise_std=0.0, illumination=0.0))
    predicted, seen = [], []
    for fraction in BEND_FRACTIONS:
        kappa = fraction * 1.5 / length_um
        for heading in np.arange(HEADINGS) * math.pi / HEADINGS:
            for shift in SHIFTS_PX:
                x, y = 0.5 * side + shift * upp, 0.5 * side + 0.5 * shift * upp
                pose = Swarm(stamp_ns=0, x_um=x, y_um=y, heading_rad=float(heading), length_um=length_um)
                blob = analyse(camera.render(pose, [], RibbonShape(curvature_per_um=kappa)), vision).swarm
                if blob is None:
                    continue
                dx, dy = (blob.col + 0.5) * upp - x, side - (blob.row + 0.5) * upp - y
                predicted.append(kappa * length_um ** 2 / 24.0)
                seen.append(-dx * math.sin(heading) + dy * math.cos(heading))
    if not predicted:
        return 1.0
    p = np.array(predicted)
    return float(p @ np.array(seen) / (p @ p))
