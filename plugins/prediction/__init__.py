"""Target prediction: where a bouncing target will be, and the constant-velocity Kalman filter that estimates
its velocity. Pure functions over numpy arrays and a world's clearance field; no bus, no plugin."""

from __future__ import annotations

from .bounce import Arena, Trajectory, predict, trajectory
from .kalman import CVState, cv_init, cv_predict, cv_reflect, cv_update

__all__ = ["Arena", "CVState", "Trajectory", "cv_init", "cv_predict", "cv_reflect", "cv_update", "predict",
           "trajectory"]
