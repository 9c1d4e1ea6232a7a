"""The ``excite`` controller: a safe excitation for `swarmbus fit` (limits, walls, lost swarm, end)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from swarmbus_plugins.excitation.law import Excitation, box_clearance, planned, safe_direction, schedule
from swarmbus_plugins.excitation.node import Excite

from swarmbus.config.registry import registry
from swarmbus.config.world import World
from swarmbus.contract.messages import Swarm
from swarmbus.contract.testing import make_plugin

EXC = Excitation()


def test_is_registered_as_a_controller():
    info = registry().plugin("excite")
    assert info.kind == "controller" and info.cls.inputs == ("swarm",) and info.cls.outputs == ("command",)


def test_the_schedule_mixes_steps_and_sweeps_and_repeats_per_seed():
    plan = schedule(EXC, 3, 40)
    assert {s.kind for s in plan} == {0, 1, 2}
    assert plan == schedule(EXC, 3, 40) and plan != schedule(EXC, 4, 40)
    alphas = np.array([s.alpha_rad for s in plan])
    assert np.ptp(np.unwrap(np.sort(alphas))) > math.pi  # directions all round, so reversals happen


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 10_000), st.floats(0, 300), st.floats(1.0, 3999.0), st.floats(1.0, 3999.0))
def test_pitch_stays_within_limits_and_near_walls_the_direction_leads_away(seed, t, x, y):
    plan = schedule(EXC, seed, 100)
    alpha, gamma = planned(EXC, plan, t)
    assert EXC.gamma_min_rad - 1e-12 <= gamma <= EXC.gamma_max_rad + 1e-12
    clear = box_clearance(4000.0, 4000.0)
    out = safe_direction(alpha, x, y, EXC, clear)
    if clear(x, y) < EXC.margin_um:
        step = 20.0
        nx, ny = x + step * math.cos(out), y + step * math.sin(out)
        assert clear(nx, ny) >= clear(x, y) - 1e-6  # never toward the nearest border
    else:
        assert math.isclose(math.remainder(out - alpha, 2 * math.pi), 0.0, abs_tol=1e-12)


def _swarm(t_s: float, x: float = 2000.0, y: float = 2000.0, lost: bool = False) -> Swarm:
    return Swarm(stamp_ns=int(t_s * 1e9), x_um=x, y_um=y, heading_rad=0.0, length_um=200.0, confidence=1.0,
                 lost=lost)


def test_the_node_excites_then_ends_the_run_and_switches_off():
    plugin, node = make_plugin(Excite, {"duration_s": 10.0}, world=World("open", (4000.0, 4000.0)), seed=2)
    for k in range(120):
        plugin.on_message("swarm", _swarm(k * 0.1))
    cmds = [m for t, m in node.published if t == "command"]
    on = [c for c in cmds if c.enabled]
    assert len(on) == 100 and not cmds[-1].enabled
    assert len({round(c.alpha_d_rad, 3) for c in on}) > 3 and len({round(c.gamma_v_rad, 3) for c in on}) > 1
    assert node.stop_reason == "excitation finished"


def test_a_lost_swarm_switches_the_field_off_and_ends_the_run():
    plugin, node = make_plugin(Excite, {"lost_stop_s": 1.0}, world=World("open", (4000.0, 4000.0)), seed=2)
    plugin.on_message("swarm", _swarm(0.0))
    assert node.last("command").enabled
    for k in range(1, 8):
        plugin.on_message("swarm", _swarm(k * 0.1, lost=True))
        assert not node.last("command").enabled
    assert node.stop_reason is None  # 0.6 s lost: waits
    for k in range(8, 14):
        plugin.on_message("swarm", _swarm(k * 0.1, lost=True))
    assert node.stop_reason == "swarm lost"
    plugin.on_message("swarm", _swarm(1.5))
    assert not node.last("command").enabled  # stays off once stopped
