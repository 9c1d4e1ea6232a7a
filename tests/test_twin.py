"""The twin's simulator parameters from a fit: the mobility the recording showed, mapped through the base's
mobility map and ceiling (plugins/simulator/twin.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from swarmbus_plugins.simulator.identify import FitResult, MobilityTrack
from swarmbus_plugins.simulator.physics import MobilityMap, SwarmModel, _ou
from swarmbus_plugins.simulator.twin import simulator_params, twin_mobility, twin_mobility_stderr

PAPER_LIKE = replace(SwarmModel(), v_max_um_s=36.0, mobility_std=0.2, mobility_patch_std=0.25, mobility_ceiling=1.0)


def _whole_mobility(model: SwarmModel, draws: int = 40_000) -> np.ndarray:
    """The simulator's own factor on v_max (SwarmModel.whole_mobility over its MobilityMap) at random times and
    places of 100 seeded arenas."""
    rng = np.random.default_rng(5)
    maps = [MobilityMap(model.mobility_patch_std, model.mobility_patch_um, np.random.default_rng(k)) for k in range(100)]
    xy = rng.uniform(0.0, 4000.0, (draws, 2))
    z = rng.standard_normal(draws)
    return np.array([model.whole_mobility(z[i], maps[i % 100](*xy[i])) for i in range(draws)])


def _fitted(v_max: float, spread: float) -> FitResult:
    values = {"command_latency_s": 0.25, "tau_heading_s": 0.6, "max_turn_rate_rad_s": 0.6, "v_max_um_s": v_max,
              "speed_exponent": 1.0, "tau_speed_s": 0.6, "motion_bias_rad": 0.06, "drift_x_um_s": 3.0,
              "drift_y_um_s": 1.5, "noise_um_sqrt_s": 1.0, "mobility_std": spread}
    return FitResult(values, {k: 0.05 * abs(v) + 0.01 for k, v in values.items()}, {}, 100)


def test_a_twin_on_a_base_without_mobility_map_or_ceiling_takes_the_fitted_mobility_as_it_is():
    params = simulator_params(_fitted(40.0, 0.12), SwarmModel())
    assert params["v_max_um_s"] == 40.0 and params["mobility_std"] == 0.12
    assert twin_mobility(0.12, SwarmModel()) == (0.12, 1.0)


def test_a_twins_whole_mobility_has_the_mean_and_spread_the_recording_showed_under_the_bases_map_and_ceiling():
    # what a fit of this plant reads: the speed scale v_max times the whole factor's mean, and its spread
    plant = _whole_mobility(PAPER_LIKE)
    fitted = _fitted(PAPER_LIKE.v_max_um_s * plant.mean(), plant.std() / plant.mean())
    params = simulator_params(fitted, replace(PAPER_LIKE, mobility_std=0.0))
    twin = _whole_mobility(replace(PAPER_LIKE, mobility_std=params["mobility_std"]))
    # the twin's long-run speed scale is the plant's (taken as fitted, the map and the ceiling cut it by 13 %)
    assert params["v_max_um_s"] * twin.mean() == pytest.approx(PAPER_LIKE.v_max_um_s * plant.mean(), rel=0.01)
    assert twin.std() / twin.mean() == pytest.approx(plant.std() / plant.mean(), abs=0.01)
    assert params["mobility_std"] == pytest.approx(0.2, abs=0.02)
    assert params["v_max_um_s"] == pytest.approx(36.0, rel=0.01)


def test_a_spread_the_bases_map_alone_exceeds_gives_a_twin_without_time_mobility():
    time_std, mean = twin_mobility(0.05, PAPER_LIKE)
    assert time_std == 0.0
    assert mean == pytest.approx(_whole_mobility(replace(PAPER_LIKE, mobility_std=0.0)).mean(), rel=0.01)


def test_the_errors_written_beside_the_twins_mapped_values_are_mapped_with_them():
    fitted = _fitted(30.0, 0.25)
    se = twin_mobility_stderr(fitted, PAPER_LIKE)
    params = simulator_params(fitted, PAPER_LIKE)
    assert se["v_max_um_s"] / params["v_max_um_s"] == pytest.approx(fitted.stderr["v_max_um_s"] / 30.0, rel=0.01)
    # near the map's own spread the time std moves faster than the spread it makes
    assert se["mobility_std"] > fitted.stderr["mobility_std"]


def test_a_time_mobility_bounded_by_the_maps_own_spread_keeps_an_error_up_to_where_the_spread_may_reach():
    # a spread read at 0 +- 0.11 where the map alone spreads the factor by some 0.18: the time std is 0, and
    # the data allow spreads up to 0.22 (two errors), so a time std that large must not lie beyond two errors
    fitted = _fitted(30.0, 0.0)
    fitted.stderr["mobility_std"] = 0.11
    reach = 0.22
    se = twin_mobility_stderr(fitted, PAPER_LIKE)["mobility_std"]
    allowed = twin_mobility(reach, PAPER_LIKE)[0]
    assert twin_mobility(0.0, PAPER_LIKE)[0] == 0.0 and allowed > 0.1
    assert 2.0 * se == pytest.approx(allowed, rel=0.05)


def _recording_spread(model: SwarmModel, t_s: np.ndarray, xy_um: np.ndarray, arenas: int = 100) -> float:
    """The spread of 2-s windows' mean mobility factor (every 1 s) about their mean along a path sampled every
    0.5 s, as the simulator's own map and drifting factor make it, over ``arenas`` seeded arenas and days."""
    rel_var = []
    for k in range(arenas):
        rng = np.random.default_rng([7, k])
        field = MobilityMap(model.mobility_patch_std, model.mobility_patch_um, rng)
        z = [rng.standard_normal()]
        for _ in t_s[1:]:
            z.append(_ou(z[-1], model.mobility_tau_s, 0.5, rng.standard_normal()))
        factor = np.array([model.whole_mobility(z[i], field(*xy_um[i])) for i in range(len(t_s))])
        windows = np.array([factor[i:i + 5].mean() for i in range(0, len(t_s) - 4, 2)])
        rel_var.append(windows.var() / windows.mean() ** 2)
    return math.sqrt(float(np.mean(rel_var)))


def test_a_twins_time_mobility_counts_only_the_share_of_the_map_and_of_its_drift_the_recordings_path_showed():
    # 5 minutes over about a 1000-um patch of a 600-um map: the windows saw part of the map's variance and of a
    # 20-s factor's, so the whole law (over the arena and all time) would take the map for too much of it
    plant = replace(PAPER_LIKE, mobility_ceiling=0.0)
    t = np.arange(0.0, 300.01, 0.5)
    xy = np.stack([2000.0 + 500.0 * np.sin(2 * np.pi * t / 70.0), 2000.0 + 450.0 * np.sin(2 * np.pi * t / 53.0)], axis=1)
    starts = np.arange(0, len(t) - 4, 2)
    points = starts[:, None] + np.array([0, 2, 4])[None, :]
    track = MobilityTrack(t[points], xy[points])
    spread = _recording_spread(plant, t, xy)
    assert twin_mobility(spread, plant, track)[0] == pytest.approx(0.2, abs=0.015)
    assert twin_mobility(spread, plant)[0] < 0.18
