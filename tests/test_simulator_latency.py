"""Actuation latency: a scheduled drive acts from its time on; the node delays commands by command_latency_s."""

from __future__ import annotations

import math

import pytest
from swarmbus_plugins.simulator.node import Simulator, command_effect_ns
from swarmbus_plugins.simulator.physics import Drive, Setup, Simulation, SwarmModel

from swarmbus.config.registry import registry
from swarmbus.config.world import World
from swarmbus.contract.messages import Command
from swarmbus.contract.testing import make_plugin

STEP = 100_000_000  # 0.1 s
QUIET = SwarmModel(noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0)


def _sim() -> Simulation:
    return Simulation(World("open", (3000.0, 3000.0)), QUIET, Setup(start_um=(1500.0, 1500.0), n_targets=0), seed=1)


def test_a_scheduled_drive_acts_from_the_first_substep_at_or_after_its_time() -> None:
    sim = _sim()
    sim.schedule(150_000_000, Drive(0.0, 1.0, True))
    sim.advance(150_000_000)
    assert (sim.swarm.x_um, sim.swarm.speed_um_s) == (1500.0, 0.0)  # 15 substeps, field still off
    sim.advance(160_000_000)
    assert sim.swarm.x_um > 1500.0 and sim.drive.enabled


def test_later_schedules_follow_in_time_order_and_cancel_forgets_them() -> None:
    sim = _sim()
    sim.schedule(300_000_000, Drive(0.0, 0.0, False))
    sim.schedule(100_000_000, Drive(0.0, 1.0, True))
    sim.advance(200_000_000)
    assert sim.drive.enabled
    sim.advance(400_000_000)
    assert not sim.drive.enabled
    sim.schedule(500_000_000, Drive(math.pi, 1.0, True))
    sim.cancel_scheduled()
    sim.advance(700_000_000)
    assert not sim.drive.enabled


def test_effect_time_is_stamp_plus_latency_and_a_late_drive_starts_at_the_next_substep() -> None:
    assert command_effect_ns(1_000, 0.15) == 1_000 + 150_000_000
    assert command_effect_ns(5, 0.0) == 5
    sim = _sim()
    sim.advance(300_000_000)
    sim.schedule(command_effect_ns(0, 0.15), Drive(0.0, 1.0, True))  # heard after its time: acts from now
    sim.advance(310_000_000)
    assert sim.drive.enabled and sim.swarm.x_um > 1500.0


def _x_after_command(latency_s: float, ticks: int) -> list[float]:
    plugin, node = make_plugin(Simulator, {"camera_fps": 0.0, "n_targets": 0, "noise_um_sqrt_s": 0.0,
                                           "heading_noise_rad_sqrt_s": 0.0, "command_latency_s": latency_s},
                               world=registry().worlds["open"](), seed=3)
    xs = []
    for k in range(ticks):
        node.time_ns = k * STEP
        plugin.on_tick(node.time_ns)
        xs.append(node.last("truth").swarm.x_um)
        plugin.on_message("command", Command(stamp_ns=node.time_ns, alpha_d_rad=0.0, gamma_v_rad=1.0))
    return xs


@pytest.mark.parametrize("latency_s", [0.0, 0.25, 0.3])
def test_the_node_delays_a_command_by_its_latency(latency_s: float) -> None:
    xs = _x_after_command(latency_s, 8)
    first_move = next(k for k, x in enumerate(xs) if x > 1500.0)
    # Truth at tick k shows the interval before it: a command acting from t = L shows from the tick after L.
    assert first_move == math.floor(latency_s / 0.1 + 1e-9) + 1
    assert xs[first_move - 1] == 1500.0


def test_latency_shifts_the_whole_trajectory() -> None:
    a, b = _x_after_command(0.0, 30), _x_after_command(0.3, 33)
    assert b[3:] == pytest.approx(a, abs=1e-9)
