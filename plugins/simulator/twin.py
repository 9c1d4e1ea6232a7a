"""From an identified plant (:class:`.identify.FitResult`) to the simulator parameters of its twin.

Pure functions. Most fitted values are the twin's parameters as they are; two are not. The latency is the
delay from stamp to action, which the simulator's substeps round (:func:`twin_latency`). The speed scale and
the mobility std are what the recording's swarm showed: the mean and spread of its whole mobility factor.
The simulator multiplies its time factor (``mobility_std``) by the base's spatial map
(``mobility_patch_std``) and caps the product at ``mobility_ceiling``. Both are inherited by the twin, so
taking the fitted values as they are would count the map and the ceiling twice: on paper-rig plants the
twin's mean speed came out 14 % slow (docs/twin.md, section 3). :func:`twin_mobility` picks the twin's time
std and v_max so that its whole factor has the fitted spread and mean.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm
from swarmbus_plugins.simulator.identify import UNLIMITED_TURN_RATE, FitResult
from swarmbus_plugins.simulator.physics import SwarmModel

#: The twin's time mobility std is at most this (as the simulator's factor is floored at 0.1, a larger std
#: hardly spreads it further).
MAX_TIME_STD = 1.0
#: Normal quantiles per factor on which the whole factor's law is integrated: deterministic, and within
#: 1e-3 of a million-draw Monte Carlo for the paper rig's mobility.
_QUANTILES = norm.ppf((np.arange(400) + 0.5) / 400)


def twin_latency(delay_s: float, substep_s: float = 0.01) -> float:
    """The simulator's ``command_latency_s`` whose commands act after ``delay_s`` (s, from stamp to action).

    The simulator starts a command at the first substep from stamp + latency on and moves each substep with the
    state at its end (acting half a substep early), so a latency on its grid acts after latency - substep / 2;
    the nearest grid point. The fitted value as it was came out one substep late on every plant checked
    (2000-2002, 5012, 5013): a sim plant's delay is rounded up once by its own simulator and was so again by
    the twin's."""
    return max(0.0, round(round((delay_s + 0.5 * substep_s) / substep_s) * substep_s, 6))


def whole_mobility_law(time_std: float, base: SwarmModel) -> tuple[float, float]:
    """The mean and relative std of the simulator's whole mobility factor: a time factor of std ``time_std``
    times the base's spatial map, each floored at 0.1 as the simulator floors them, capped at its ceiling. Both
    factors are taken as normal (the map is a sum of eight plane waves, close to normal)."""
    t = np.maximum(0.1, 1.0 + time_std * _QUANTILES)[:, None]
    s = np.maximum(0.1, 1.0 + base.mobility_patch_std * _QUANTILES)[None, :]
    y = t * s
    if base.mobility_ceiling > 0:
        y = np.minimum(y, base.mobility_ceiling)
    mean = float(y.mean())
    return mean, float(y.std()) / mean


def twin_mobility(spread: float, base: SwarmModel) -> tuple[float, float]:
    """The time mobility std that gives the base's whole factor the relative std ``spread`` (the fitted
    ``mobility_std``) and that factor's mean, which the twin's v_max divides out. Where the map alone spreads
    the factor more than ``spread``, the time std is 0; it is at most MAX_TIME_STD."""
    if not base.mobility_structured:
        return min(spread, MAX_TIME_STD), 1.0
    if spread <= whole_mobility_law(0.0, base)[1]:
        time_std = 0.0
    elif spread >= whole_mobility_law(MAX_TIME_STD, base)[1]:
        time_std = MAX_TIME_STD
    else:
        time_std = brentq(lambda s: whole_mobility_law(s, base)[1] - spread, 0.0, MAX_TIME_STD, xtol=1e-5)
    return time_std, whole_mobility_law(time_std, base)[0]


def twin_mobility_stderr(result: FitResult, base: SwarmModel) -> dict[str, float]:
    """The standard errors of the twin's v_max and time mobility std, mapped from the fitted values' by
    :func:`twin_mobility` (the spread's by the difference over +-1 error)."""
    v, se = result.values, result.stderr
    _, mean = twin_mobility(v["mobility_std"], base)
    spread_se = se["mobility_std"] if math.isfinite(se["mobility_std"]) else MAX_TIME_STD
    low, high = (twin_mobility(max(0.0, v["mobility_std"] + d), base)[0] for d in (-spread_se, spread_se))
    return {"v_max_um_s": se["v_max_um_s"] / mean, "mobility_std": 0.5 * (high - low)}


def simulator_params(result: FitResult, base: SwarmModel, substep_s: float = 0.01) -> dict[str, object]:
    """The simulator parameters (``[nodes.<sim>.params]``) the fit sets on ``base``'s simulator (its model, with
    gamma_m, the mobility map and ceiling the twin inherits), which integrates in ``substep_s``."""
    v = result.values
    read = {k: math.isfinite(result.stderr.get(k, 0.0)) for k in ("noise_um_sqrt_s", "mobility_std")}
    turn = v["max_turn_rate_rad_s"]
    if read["mobility_std"]:
        time_std, mean = twin_mobility(v["mobility_std"], base)
    else:  # unread (identify.NOISE_UNREAD): the base's
        time_std = base.mobility_std
        mean = whole_mobility_law(time_std, base)[0] if base.mobility_structured else 1.0
    return {
        "command_latency_s": twin_latency(v["command_latency_s"], substep_s),
        "tau_heading_s": round(v["tau_heading_s"], 4),
        "max_turn_rate_rad_s": 0.0 if turn >= UNLIMITED_TURN_RATE else round(turn, 4),
        "v_max_um_s": round(v["v_max_um_s"] / mean, 3),
        "gamma_m_rad": base.gamma_m_rad,
        "speed_exponent": round(v["speed_exponent"], 4),
        "tau_speed_s": round(v["tau_speed_s"], 4),
        "motion_bias_rad": round(v["motion_bias_rad"], 5),
        "drift_um_s": [round(v["drift_x_um_s"], 4), round(v["drift_y_um_s"], 4)],
        "noise_um_sqrt_s": round(v["noise_um_sqrt_s"] if read["noise_um_sqrt_s"] else base.noise_um_sqrt_s, 4),
        "heading_noise_rad_sqrt_s": round(v.get("heading_noise_rad_sqrt_s", base.heading_noise_rad_sqrt_s), 4),
        "slip_max_um_s": round(v.get("slip_max_um_s", base.slip_max_um_s), 4),
        "mobility_std": round(time_std, 4),
    }
