"""The camera's frame against the coil's: commands and detections live in the camera's (image) frame, the
field in the coil's. A direction ``alpha`` in the coil's frame appears in the image at
``rotation + (-alpha if mirrored else alpha)``; `swarmbus calibrate axes` measures both numbers and the
actuators turn every commanded direction back into their own frame."""

from __future__ import annotations

import math


def camera_angle(coil_rad: float, rotation_rad: float, mirrored: bool) -> float:
    """The image-frame angle of a direction given in the coil's frame."""
    return rotation_rad + (-coil_rad if mirrored else coil_rad)


def coil_angle(camera_rad: float, rotation_rad: float, mirrored: bool) -> float:
    """The coil-frame angle of a direction given in the image's frame (the inverse of :func:`camera_angle`)."""
    d = camera_rad - rotation_rad
    return -d if mirrored else d


def compose_axes(fitted_rad: float, fitted_mirrored: bool, applied_rad: float, applied_mirrored: bool
                 ) -> tuple[float, bool]:
    """The camera's true mount from a fit made while a calibration (``applied``) already corrected the commands:
    the fit then sees true ∘ inverse(applied), so true = fit ∘ applied."""
    mirrored = fitted_mirrored != applied_mirrored
    rotation = fitted_rad + (-applied_rad if fitted_mirrored else applied_rad)
    return math.remainder(rotation, 2 * math.pi), mirrored
