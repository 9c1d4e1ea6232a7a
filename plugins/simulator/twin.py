"""From an identified plant (:class:`.identify.FitResult`) to the simulator parameters of its twin.

Pure functions. Most fitted values are the twin's parameters as they are; two are not. The latency is the
delay from stamp to action, which the simulator's substeps round (:func:`twin_latency`). The speed scale and
the mobility std are what the recording's swarm showed: the mean and spread of its whole mobility factor.
The simulator multiplies its time factor (``mobility_std``) by the base's spatial map
(``mobility_patch_std``) and caps the product at ``mobility_ceiling``. Both are inherited by the twin, so
taking the fitted values as they are would count the map and the ceiling twice: on paper-rig plants the
twin's mean speed came out 14 % slow (docs/twin.md, section 3). :func:`twin_mobility` picks the twin's time
std and v_max so that its whole factor has the fitted mean over the long run and, over a recording like the
one fitted, its fitted spread: the recording's windows show only part of the map's and the time factor's
variance, as much as its track covers (:func:`seen_spread_law`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm
from swarmbus_plugins.simulator.identify import UNLIMITED_TURN_RATE, FitResult, MobilityTrack
from swarmbus_plugins.simulator.physics import MobilityMap, SwarmModel

#: The twin's time mobility std is at most this (as the simulator's factor is floored at 0.1, a larger std
#: hardly spreads it further).
MAX_TIME_STD = 1.0
#: Normal quantiles per factor on which the whole factor's law is integrated: deterministic, and within
#: 1e-3 of a million-draw Monte Carlo for the paper rig's mobility.
_QUANTILES = norm.ppf((np.arange(400) + 0.5) / 400)
#: Draws of the map and of the time factor over a recording's track (the same for every time std tried, so
#: the spread it gives is smooth in the std and deterministic) and their seed.
SEEN_DRAWS = 200
SEEN_SEED = 16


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


def _unit_process(t_s: np.ndarray, tau_s: float, rng: np.random.Generator, draws: int) -> np.ndarray:
    """``draws`` paths of a unit Ornstein-Uhlenbeck process of correlation time ``tau_s`` at the times
    ``t_s`` (any shape; each path starts from the stationary law), exact at any spacing."""
    flat = t_s.ravel()
    order = np.argsort(flat, kind="stable")
    keep = np.exp(-np.diff(flat[order]) / tau_s)
    e = rng.standard_normal((draws, len(flat)))
    z = np.empty_like(e)
    z[:, 0] = e[:, 0]
    for k in range(1, len(flat)):
        z[:, k] = keep[k - 1] * z[:, k - 1] + math.sqrt(1.0 - keep[k - 1] ** 2) * e[:, k]
    out = np.empty_like(z)
    out[:, order] = z
    return out.reshape((draws, *t_s.shape))


def seen_spread_law(base: SwarmModel, track: MobilityTrack | None) -> Callable[[float], float]:
    """The relative spread of the whole mobility factor that the windows of a recording along ``track`` show
    about their mean, for a time factor of std s, expected over the map's and the time factor's draws (None: the
    whole factor's over the arena and all time, :func:`whole_mobility_law`).

    The fit reads the mobility from how the windows' speed factors spread about the recording's own speed
    scale. Over the rendered paper rig's 5-minute identification run the windows saw about 0.91 of its 600-um
    map's variance and 0.81 of a 20-s factor's: without a ceiling the whole law took a time std of 0.2 for
    0.17; under the paper rig's ceiling the two laws differ by 0.004 (docs/twin.md, section 3)."""
    if track is None or len(track.t_s) < 2 or base.mobility_tau_s <= 0:
        return lambda s: whole_mobility_law(s, base)[1]
    rng = np.random.default_rng(SEEN_SEED)
    x, y = track.xy_um[..., 0], track.xy_um[..., 1]
    space = np.ones((SEEN_DRAWS, *x.shape))
    if base.mobility_patch_std > 0:
        for r in range(SEEN_DRAWS):
            wave = MobilityMap(1.0, base.mobility_patch_um, rng).unit_wave(x, y)
            space[r] = np.maximum(0.1, 1.0 + base.mobility_patch_std * wave)
    z = _unit_process(track.t_s, base.mobility_tau_s, rng, SEEN_DRAWS)

    def spread(time_std: float) -> float:
        factor = np.maximum(0.1, 1.0 + time_std * z) * space
        if base.mobility_ceiling > 0:
            factor = np.minimum(factor, base.mobility_ceiling)
        windows = factor.mean(axis=2)
        return float(np.sqrt((windows.var(axis=1) / windows.mean(axis=1) ** 2).mean()))

    return spread


def _time_std(spread: float, law: Callable[[float], float]) -> float:
    """The time std whose factor ``law`` spreads by ``spread``: 0 where the rest spreads it more, at most
    MAX_TIME_STD."""
    if spread <= law(0.0):
        return 0.0
    if spread >= law(MAX_TIME_STD):
        return MAX_TIME_STD
    return float(brentq(lambda s: law(s) - spread, 0.0, MAX_TIME_STD, xtol=1e-5))


def twin_mobility(spread: float, base: SwarmModel, track: MobilityTrack | None = None) -> tuple[float, float]:
    """The time mobility std that gives the base's whole factor the relative std ``spread`` (the fitted
    ``mobility_std``) over a recording along ``track`` (:func:`seen_spread_law`), and that factor's mean over
    the long run, which the twin's v_max divides out."""
    if not base.mobility_structured:
        return min(spread, MAX_TIME_STD), 1.0
    time_std = _time_std(spread, seen_spread_law(base, track))
    return time_std, whole_mobility_law(time_std, base)[0]


def twin_mobility_stderr(result: FitResult, base: SwarmModel) -> dict[str, float]:
    """The standard errors of the twin's v_max and time mobility std, mapped from the fitted values' by
    :func:`twin_mobility` (the spread's by the difference over +-1 error). Where the spread's lower error
    falls to the map's own spread the time std is bounded by 0 and its error is one-sided: half the time std
    of the spread two errors up, so that 0 +- e says the truth lies below 2 e. Mapped over +-1 error alone, a
    spread read at 0 +- 0.11 under a map of 0.18 gave a time std of 0 +- 0, for a true 0.23 (a rendered paper-rig
    variant, tools/bench_fit.py --seen)."""
    v, se = result.values, result.stderr
    law = seen_spread_law(base, result.track)
    time_std = _time_std(v["mobility_std"], law)
    mean = whole_mobility_law(time_std, base)[0]
    spread_se = se["mobility_std"] if math.isfinite(se["mobility_std"]) else MAX_TIME_STD
    low, high = (_time_std(max(0.0, v["mobility_std"] + d), law) for d in (-spread_se, spread_se))
    error = 0.5 * (high - low)
    if low == 0.0:
        error = max(error, 0.5 * (_time_std(v["mobility_std"] + 2.0 * spread_se, law) - time_std))
    return {"v_max_um_s": se["v_max_um_s"] / mean, "mobility_std": error}


def simulator_params(result: FitResult, base: SwarmModel, substep_s: float = 0.01) -> dict[str, object]:
    """The simulator parameters (``[nodes.<sim>.params]``) the fit sets on ``base``'s simulator (its model, with
    gamma_m, the mobility map and ceiling the twin inherits), which integrates in ``substep_s``."""
    v = result.values
    read = {k: math.isfinite(result.stderr.get(k, 0.0)) for k in ("noise_um_sqrt_s", "mobility_std")}
    turn = v["max_turn_rate_rad_s"]
    if read["mobility_std"]:
        time_std, mean = twin_mobility(v["mobility_std"], base, result.track)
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
        "end_exchange_um": round(v.get("end_exchange_um", base.end_exchange_um), 4),
        "mobility_std": round(time_std, 4),
    }
