"""Random streams of a plugin's own, derived from its node's seed, so that turning one effect on leaves the
draws of every other as they were (a fixed seed gives the same messages every time)."""

from __future__ import annotations

import numpy as np


def stream_rng(seed: int, stream: int) -> np.random.Generator:
    """The generator of stream ``stream`` (a constant of the plugin's) under the node seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) % 2**63, stream]))
