"""The scene shows each target's estimated velocity: an arrow to where it will be in 5 s and its speed."""

from __future__ import annotations

import math

import pytest
from swarmbus_plugins.scene import targets_entity

from swarmbus.contract.messages import Target, Targets, Time


def test_moving_targets_get_a_velocity_arrow_and_a_speed_label() -> None:
    msg = Targets(stamp_ns=0, targets=[
        Target(id=0, x_um=100.0, y_um=200.0, radius_um=104.0, vx_um_s=0.0, vy_um_s=16.0, vel_std_um_s=0.4),
        Target(id=1, x_um=900.0, y_um=200.0, radius_um=104.0, active=False)])
    ent = targets_entity(msg, Time(0, 0))
    assert len(ent.spheres) == 2 and len(ent.arrows) == 1
    arrow = ent.arrows[0]
    yaw = 2.0 * math.atan2(arrow.pose.orientation.z, arrow.pose.orientation.w)
    assert yaw == pytest.approx(math.pi / 2)
    assert arrow.shaft_length + arrow.head_length == pytest.approx(16.0 * 5.0 / 1000.0)
    assert "16.0±0.4 um/s" in ent.texts[0].text and ent.texts[1].text == "target 1"
