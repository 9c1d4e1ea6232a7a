"""The simulator node over swarmbus.testing.LocalNode: ticks, frames, truth, commands, watchdog, stopping."""

from __future__ import annotations

import math

import numpy as np
import pytest
from swarmbus_plugins.simulator.node import Simulator
from swarmbus_plugins.simulator.render import decode_frame

from swarmbus.config.registry import registry
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Command, Frame, Truth
from swarmbus.contract.testing import make_plugin

STEP = 100_000_000  # the sim clock's default step, 0.1 s


def _run(plugin, node, t0: int, t1: int, command=None) -> None:
    for k in range(t0, t1):
        node.time_ns = k * STEP
        plugin.on_tick(node.time_ns)
        if command is not None:
            plugin.on_message("command", command(node.last("truth")) if callable(command) else command)


def test_is_registered_as_the_actuator_with_documented_params():
    info = registry().plugin("simulator")
    assert info.kind == "actuator" and info.cls.inputs == ("command", "mode") and info.cls.outputs == ("frame", "truth")
    assert info.cls.default_rate_hz == 10.0
    doc = info.cls.__doc__
    for p in info.params():
        assert p.doc, p.name
        assert p.name in doc, f"{p.name} is not documented in the class docstring"
    assert {"stop_when_done", "camera_fps", "um_per_px", "gamma_m_rad"} <= {p.name for p in info.params()}


def test_first_tick_publishes_truth_and_a_decodable_frame():
    plugin, node = make_plugin(Simulator, {}, world=registry().worlds["maze-default"](), seed=1)
    plugin.on_tick(0)
    truth = node.last("truth")
    frame = node.last("frame")
    assert isinstance(truth, Truth) and isinstance(frame, Frame)
    assert (truth.swarm.x_um, truth.swarm.y_um) == (300.0, 300.0)
    assert len(truth.targets) == 3 and all(t.active and t.radius_um == 104.0 for t in truth.targets)
    assert frame.format == "jpeg" and frame.timestamp.sec == 0
    assert decode_frame(frame.image_bytes()).shape == (600, 600)


def test_frames_follow_camera_fps_and_truth_every_tick():
    plugin, node = make_plugin(Simulator, {"camera_fps": 5.0, "frame_format": "png"},
                               world=registry().worlds["open"](), seed=1)
    _run(plugin, node, 0, 20)
    topics = [t for t, _ in node.published]
    assert topics.count("truth") == 20 and topics.count("frame") == 10
    assert [m.stamp_ns for t, m in node.published if t == "frame"][:3] == [0, 2 * STEP, 4 * STEP]
    assert node.last("frame").format == "png"


def test_a_camera_dropping_frames_delivers_the_rest_as_they_were():
    """A twin of a rig whose detector dropped 40 % of the frames: the simulated camera delivers about 60 %, each
    the very frame the camera without drops delivers at that stamp (the drops are a stream of their own)."""
    params = {"camera_fps": 10.0, "frame_format": "png"}
    frames = {}
    for drop in (0.0, 0.4):
        plugin, node = make_plugin(Simulator, {**params, "camera_drop_share": drop}, world=registry().worlds["open"](),
                                   seed=3)
        _run(plugin, node, 0, 200)
        frames[drop] = {m.stamp_ns: m.image_bytes() for t, m in node.published if t == "frame"}
    assert len(frames[0.0]) == 200 and abs(len(frames[0.4]) / 200 - 0.6) < 0.1
    assert all(frames[0.4][k] == frames[0.0][k] for k in frames[0.4])


def test_no_command_means_field_off_and_a_command_moves_the_swarm():
    plugin, node = make_plugin(Simulator, {}, world=registry().worlds["open"](), seed=2)
    _run(plugin, node, 0, 30)
    s = node.last("truth").swarm
    assert (s.x_um, s.y_um) == (1500.0, 1500.0)
    go = Command(stamp_ns=0, alpha_d_rad=math.pi / 2, gamma_v_rad=1.0)
    _run(plugin, node, 30, 130, command=go)  # 10 s north at up to 45 um/s
    s = node.last("truth").swarm
    assert 1500 + 300 < s.y_um < 1500 + 460 and abs(s.x_um - 1500) < 60
    assert s.heading_rad == pytest.approx(math.pi / 2, abs=0.3)
    off = Command(stamp_ns=0, alpha_d_rad=0.0, gamma_v_rad=1.0, enabled=False)
    _run(plugin, node, 130, 160, command=off)
    y = node.last("truth").swarm.y_um
    _run(plugin, node, 160, 190, command=off)
    assert node.last("truth").swarm.y_um == pytest.approx(y, abs=0.5)


def test_watchdog_turns_the_field_off_without_commands():
    plugin, node = make_plugin(Simulator, {"watchdog_s": 0.5}, world=registry().worlds["open"](), seed=2)
    plugin.on_tick(0)
    node.time_ns = 0
    plugin.on_message("command", Command(stamp_ns=0, alpha_d_rad=0.0, gamma_v_rad=1.0))
    _run(plugin, node, 1, 60)
    x_a = node.last("truth").swarm.x_um
    _run(plugin, node, 60, 90)
    assert 1500 < x_a < 1500 + 45 * 1.0  # moved for about the watchdog time, then coasted to a stop
    assert node.last("truth").swarm.x_um == pytest.approx(x_a, abs=0.5)


def test_chasing_every_target_stops_the_run_and_counts_deterministically():
    def chase(truth: Truth) -> Command:
        active = [t for t in truth.targets if t.active]
        s = truth.swarm
        g = min(active, key=lambda t: math.hypot(t.x_um - s.x_um, t.y_um - s.y_um)) if active else None
        if g is None:
            return Command(stamp_ns=truth.stamp_ns, alpha_d_rad=0.0, gamma_v_rad=0.0, enabled=False)
        return Command(stamp_ns=truth.stamp_ns, alpha_d_rad=math.atan2(g.y_um - s.y_um, g.x_um - s.x_um),
                       gamma_v_rad=1.0)

    results = []
    for _ in range(2):
        plugin, node = make_plugin(Simulator, {"camera_fps": 0.0}, world=registry().worlds["open"](), seed=5)
        _run(plugin, node, 0, 3000, command=chase)
        assert node.stop_reason == "all targets tracked"
        truth = node.last("truth")
        assert not any(t.active for t in truth.targets)
        assert not any(t == "frame" for t, _ in node.published)
        stop_at = next(m.stamp_ns for t, m in node.published if t == "truth" and not any(x.active for x in m.targets))
        results.append((stop_at, truth.swarm.x_um, truth.swarm.y_um))
    assert results[0] == results[1]


def test_collisions_reach_truth():
    plugin, node = make_plugin(Simulator, {"camera_fps": 0.0, "n_targets": 0},
                               world=registry().worlds["maze-default"](), seed=1)
    _run(plugin, node, 0, 200, command=Command(stamp_ns=0, alpha_d_rad=math.pi / 2, gamma_v_rad=1.0))
    truth = node.last("truth")
    assert truth.collisions == 1  # drove north into the wall above the start and stayed against it
    assert truth.swarm.y_um == pytest.approx(550 - 100, abs=3.0)


def test_params_are_validated():
    with pytest.raises(SwarmbusError):
        make_plugin(Simulator, {"camera_fps": -1.0}, world=registry().worlds["open"]())
    with pytest.raises(SwarmbusError):
        make_plugin(Simulator, {"frame_format": "gif"}, world=registry().worlds["open"]())
    with pytest.raises(SwarmbusError):
        make_plugin(Simulator, {"swarm_lenght_um": 10.0}, world=registry().worlds["open"]())
    with pytest.raises(ValueError):
        make_plugin(Simulator, {"start_um": [1.0]}, world=registry().worlds["open"]())
    plugin, _ = make_plugin(Simulator, {"start_um": [400.0, 2500.0], "contact_radius_um": 50.0},
                            world=registry().worlds["open"]())
    assert (plugin.sim.swarm.x_um, plugin.sim.swarm.y_um) == (400.0, 2500.0)
    assert plugin.sim.model.contact_radius_um == 50.0
    assert np.isfinite(plugin.sim.swarm.heading_rad)
