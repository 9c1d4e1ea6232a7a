"""Identify the simulator's plant from a recording's commands and detections alone (no truth needed).

Pure functions over numpy arrays. The model is the simulator's :class:`~.physics.SwarmModel` as the swarm
feels it: a command stamped t acts from t + latency; the heading turns toward alpha_d with a first-order lag
(``tau_heading_s``) capped at ``max_turn_rate_rad_s``, head-tail symmetric (a command more than pi/2 off the
motion reverses the rolling sense); the speed follows v_max * (|gamma| / gamma_m) ** speed_exponent with a
lag ``tau_speed_s``; the motion is turned by ``motion_bias_rad`` off the axis and a uniform drift is added.
What the base profile's simulator has beside (flows, alignment loss, stiction band, the seen ribbon's bend and
end exchange, the slip's correlation time) is known structure: the twin inherits it, so the fit models it as
the base says instead of absorbing it into the fitted parameters (docs/twin.md, section 3). The heading noise
and, where the base has a slip, its bound are a guess the recording can check, so the fit reads them.

The estimation is multiple shooting: from every few detections a short window (``horizon_s``) of the model
is run from the detected position and axis through the delayed commands, and the predicted positions are
compared with the detected ones. ``scipy.optimize.least_squares`` (trust-region reflective, bounds, a
soft-L1 loss so wall contacts and detector glitches do not drag the fit) minimises those residuals. The
latency is first profiled over a grid of whole substeps around the best value (coarsely with the other
parameters held, then finely with them refitted at each point, as the latency trades against the lags), then
fitted jointly with the rest within two substeps of the profile's best point: a substep in which a delayed
command switches is split at the switch, so the prediction is continuous in the latency. Why scipy: a
maintained, bounded, robust nonlinear least-squares solver with the Jacobian that the uncertainties need; a
Kalman smoother would need the same model written as a state space with a hand-derived Jacobian of the
turn-rate cap and the head-tail flip, for no gain in what is identified.

Uncertainties are cluster-robust (sandwich) standard errors, one cluster the windows starting within one
burn-in and horizon of each other, because such windows share detections and one window's residuals share its
initial error. They hold the noise's share of the error, not the bias of a model that cannot follow the plant
(a mobility drifting within the recording); v_max's also counts the recording's mean mobility, which a
recording cannot tell from v_max. docs/twin.md gives their calibration on known plants. The detection jitter
(white, per axis) is minus the lag-1 autocovariance of the one-step prediction errors. The position diffusion
comes from how the windows' errors grow with the step: their squared size is regressed (non-negative least
squares, ``scipy.optimize.nnls``) on the jitter's constant, the diffusion's growth in k, the base's known
heading noise (a fixed offset) and the model errors that grow with the predicted displacement; its error is a
block bootstrap over the windows (of the squared diffusion, unbounded, so that a diffusion fitted at 0 keeps
an error). The mobility's std is the spread of a per-window speed factor beyond its estimation noise, the
spread the same factors have on synthetic copies of the windows with the fitted noise and no mobility
variation (a parametric bootstrap with a fixed seed). Where those factors measure a mobility clearly, the
growth regression takes it as known, and the diffusion and the mobility are estimated in turn until they agree.
The heading noise comes from the growth of the detected axis's errors beside the axis's own jitter (minus the
lag-1 autocovariance of its one-step errors), the slip's bound from the growth of the position errors across the
predicted axis beside that along it (see :func:`_heading_noise`, :func:`_slip`); both are read before the
diffusion, whose known share then holds them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares, lsq_linear, nnls
from scipy.signal import lfilter
from scipy.stats import chi2
from swarmbus_plugins.simulator.physics import SwarmModel
from threadpoolctl import threadpool_limits

from swarmbus.contract.errors import SwarmbusError

#: The parameters fitted by least squares, in this order, with their bounds.
NAMES = ("tau_heading_s", "max_turn_rate_rad_s", "v_max_um_s", "speed_exponent", "tau_speed_s",
         "motion_bias_rad", "drift_x_um_s", "drift_y_um_s")
LOWER = np.array([0.02, 0.05, 1.0, 0.3, 0.02, -0.5, -30.0, -30.0])
UPPER = np.array([3.0, 8.0, 300.0, 3.0, 3.0, 0.5, 30.0, 30.0])
#: A fitted turn rate at or above this is reported as unlimited (0): the lag alone explains the turns.
UNLIMITED_TURN_RATE = 6.0
#: Synthetic copies of the windows' noise behind the mobility std's null spread, and their fixed seed (the same
#: recording gives the same fit).
MOBILITY_NULL_COPIES = 8
MOBILITY_NULL_SEED = 16
#: The diffusion's growth regression: synthetic copies of the known noise (heading noise, slip, end
#: exchange: their share of the windows' errors; half for the offset, half for the weights), block-bootstrap
#: replicates for its standard error, the blocks' length (s), the seed.
KNOWN_NOISE_COPIES = 32
#: Rounds of the heading noise's read, each drawing its growth at the last estimate (the cap makes it nonlinear).
HEADING_NOISE_ROUNDS = 3
DIFFUSION_BOOTSTRAP = 100
DIFFUSION_BLOCK_S = 4.0
DIFFUSION_SEED = 17
#: The lags (detection periods) whose mean autocovariance of the one-step position errors stands for the
#: errors' slow share at lag 1 (:func:`position_jitter`; for longer intervals, the pairs that start as far
#: after the first one ends as these do after a one-frame interval ends: 1 to 4 frames). An even count: the
#: sample autocovariances of differenced jitter alternate in sign from lag to lag, and a pair of lags cancels
#: most of that. Chosen on plants 6240-6279 (docs/twin.md, section 5: the jitter's mean error 3.6 %, worst
#: 8.9 %; lag 1 alone 4.6 %, 41 %).
SLOW_LAGS = range(2, 6)
#: The longest interval (detection periods) between two detections whose prediction error the jitter is read
#: from (:func:`position_jitter`): where the detector drops frames, the pairs of intervals 1 to 3 frames long
#: that meet at a detection are some nine times as many as those of consecutive frames.
JITTER_GAPS = 3
#: The end exchange (um) at which a seen ribbon's share is drawn for its read where the base has none (the
#: share scales as its square, so only its correlation time, the base's, shapes it).
END_REFERENCE_UM = 8.0
#: The heading noise is read again where the end exchange read is this far (um) from the base's guess.
END_REREAD_UM = 1.0
#: The noise the fit reads beside the motion.
NOISE = ("detection_jitter_um", "noise_um_sqrt_s", "mobility_std")
#: What the fit says where the detections lie too seldom a few frames apart to read the noise.
NOISE_UNREAD = ("the recording could not tell {names} from the motion (reported as 0 with an unknown error): "
                "they are read from the errors of detections a few frames apart, the jitter from intervals of 1 "
                f"to {JITTER_GAPS} frames that meet at a detection, and too few lie on them (the detector dropped "
                "most frames); the "
                "twin keeps the base's values of these; for a twin with this swarm's noise, record with the "
                "camera at a rate the detector keeps up with")
#: How far off (as a fraction) the base's known share may be where the detections are of a ribbon as a camera
#: sees it: its shape (end exchange, bend) and heading noise are a guess at the lab's ribbon. Measured at the
#: truth with tools/diagnose_seen.py across the axis (where the speed's variation does not enter), the drawn
#: share missed the recorded errors by -22 % to +5 % on the paper rig and three perturbed rigs (docs/twin.md,
#: section 5); the diffusion's error counts the diffusion this moves.
SEEN_SHARE_DOUBT = 0.2
#: At most this many rounds of the diffusion given the mobility and the mobility given the diffusion, which
#: run only where the first round's mobility std is at least this many of its standard errors.
NOISE_ROUNDS = 12
MOBILITY_KNOWN_Z = 2.0
#: Refits with the mobility's path taken as known (wherever the speed factors show a mobility).
MOBILITY_PATH_ROUNDS = 2
#: The final fit moves the latency at most this many substeps from the profile's best grid point.
LATENCY_REACH = 2
#: How far (rad) off its threshold a flip decision is held in doubt (see :func:`trajectory`).
FLIP_SLACK_RAD = 0.05
#: The detection jitter leaves out the one-step windows after a flip the model decided this near (rad) its
#: threshold within three speed lags (see :func:`_jitter`).
JITTER_FLIP_SLACK_RAD = 0.15
#: A window's detected motion over its first 0.5 s sets its rolling sense when it is beyond this many stds of
#: the jitter (else the model's own sense does, see :func:`trajectory`).
SENSE_Z = 2.0

#: The fit's model error: the floor of each printed standard error, added in quadrature to the noise's share,
#: as a fraction of the value (True) or in the parameter's unit (False). The fit's model is not the plant (a
#: 0.02-s substep for the plant's 0.01 s, the flips' timing, the mobility's path), which biases each estimate by
#: a few per cent of either sign from plant to plant, whatever the recording's length; no sandwich sees it.
#: Measured on the development plants, 1000-1019 (150 s) and 2000-2003, 7000-7007 (5 min), by
#: ``tools/bench_fit.py --floors``: per length, the floor that brings the median |fit - truth| / error to a
#: normal's 0.67; the larger of the two lengths' (docs/twin.md, section 5; the fourteenth session's table also
#: brought the 90th percentile to 1.64, the nineteenth raised the heading lag's, the speed lag's, the motion
#: bias's, the exponent's and v_max's to their medians' need and left the others; the twentieth lowered v_max's
#: and the exponent's to theirs once the mobility's share on them weighed the windows as the fit does, and moved
#: most of the heading lag's into HEADING_NOISE_SHARE; the twenty-sixth lowered the jitter's from 0.035 to its
#: 5-minute need, 0.029, once it was read from intervals of 1 to 3 frames; the twenty-seventh set the end
#: exchange's from 7 rendered paper rigs, which it read 5-15 % low; read again beside the corrected diffusion
#: since the thirty-first, it reads 5 % high on average). A real swarm's misfit is at least
#: this. The diffusion's and the mobility std's errors have none: theirs (bootstraps of the errors' growth and
#: of the factors' spread) already cover their truth, and their tolerances are counted in them.
MODEL_ERROR_FLOOR: dict[str, tuple[float, bool]] = {
    "tau_heading_s": (0.02, True), "max_turn_rate_rad_s": (0.02, True), "v_max_um_s": (0.026, True),
    "speed_exponent": (0.051, False), "tau_speed_s": (0.1, True), "motion_bias_rad": (0.01, False),
    "drift_x_um_s": (0.3, False), "drift_y_um_s": (0.3, False), "command_latency_s": (0.008, False),
    "detection_jitter_um": (0.029, True), "heading_noise_rad_sqrt_s": (0.06, True), "slip_max_um_s": (0.15, True),
    "end_exchange_um": (0.1, True)}


#: The heading noise's share of a parameter's model error, per rad/sqrt(s) of the fitted heading noise: a
#: fraction of the value (True) or in the parameter's unit (False), in quadrature with MODEL_ERROR_FLOOR. The
#: fit's model turns without noise, and a noisy heading ends a capped turn early or late by more than the
#: sandwich over the recording's few turns sees. On development plants 1000-1019 (docs/twin.md, section 5): the
#: turn cap's error grew from 1.1 % (heading noise below 0.15 rad/sqrt(s)) to 6.1 % (above), and 0.3 brings
#: their median |z| to 0.66; the latency's median |z| was 0.54 below and 0.80 above (20 % beyond 2), and 0.05 s
#: brings the latter to 0.68 (plant 5131's 0.217 s for 0.262 at 0.17 rad/sqrt(s), z -3.3: the same plant
#: recorded with another seed reads 0.259, and without heading noise 0.264). The heading lag's error grew from
#: 4 % (below) to 12 % (above) at 150 s, and 0.8 % to 4.2 % at 5 minutes; one floor of 13 % over-covered the
#: quiet half (median |z| 0.29) and under-covered the noisy one (0.74). With 0.6 per rad/sqrt(s) and a 2 % floor
#: the halves come to 0.49 and 0.69 (twentieth session; fresh plants 6560-6579: 0.35 and 0.64, against 0.15 and
#: 0.64; plant 6490, 0.36 s read 1.42 at 0.33 rad/sqrt(s), was 4.0 errors off and is 3.1).
HEADING_NOISE_SHARE: dict[str, tuple[float, bool]] = {"max_turn_rate_rad_s": (0.3, True),
                                                      "command_latency_s": (0.05, False),
                                                      "tau_heading_s": (0.6, True)}

#: The share of a delay's model error that grows as the heading noise comes near the turn cap: per second of
#: (heading noise / turn cap)^2, the noise's squared turn in a second over the cap's, a fraction of the value
#: (True) or in seconds (False), in quadrature with the floors above. Where the noise turns the swarm about as
#: far in a second as the cap turns it back, the cap binds while the swarm only holds its course, which the
#: fit's noise-free heading does not have, and the latency, the heading lag and the speed lag trade against
#: each other: on 12 plants whose fitted ratio was 0.7 or more (seeds 8035-8599 of ``tools/bench_fit.py
#: --corner``, 5-minute recordings) their median |z| was 2.15, 1.24 and 1.86 without this share and 0.70, 0.46
#: and 0.77 with it; on the development plants it moves them by 0.11 at most (docs/twin.md, section 5).
NOISY_TURN_SHARE: dict[str, tuple[float, bool]] = {"command_latency_s": (0.25, False),
                                                   "tau_heading_s": (1.0, True), "tau_speed_s": (0.6, True)}


def noisy_turn_ratio(values: dict[str, float]) -> float:
    """The fitted heading noise over the turn cap (sqrt(s)); 0 for an unlimited cap, which never binds."""
    cap = values.get("max_turn_rate_rad_s", UNLIMITED_TURN_RATE)
    return values.get("heading_noise_rad_sqrt_s", 0.0) / max(cap, 1e-3) if cap < UNLIMITED_TURN_RATE else 0.0


def with_floors(values: dict[str, float], stderr: dict[str, float]) -> dict[str, float]:
    """``stderr`` with each floored name's :func:`model_error_floor` added in quadrature."""
    floored = (MODEL_ERROR_FLOOR.keys() | HEADING_NOISE_SHARE.keys() | NOISY_TURN_SHARE.keys()) & stderr.keys()
    return {name: math.hypot(e, model_error_floor(name, values)) if name in floored else e
            for name, e in stderr.items()}


def model_error_floor(name: str, values: dict[str, float]) -> float:
    """The floor of ``name``'s standard error at the fitted ``values`` (its own, the heading noise's and the
    turn cap's; an unlimited cap adds no noisy-turn share)."""
    value = abs(values[name])
    noise = values.get("heading_noise_rad_sqrt_s", 0.0)
    terms = []
    for table, scale in ((MODEL_ERROR_FLOOR, 1.0), (HEADING_NOISE_SHARE, noise),
                         (NOISY_TURN_SHARE, noisy_turn_ratio(values) ** 2)):
        share, relative = table.get(name, (0.0, False))
        terms.append(share * scale * (value if relative else 1.0))
    return math.hypot(*terms)


#: What to record instead, named in every excitation error.
RECORD_INSTEAD = ("record an identification run instead: `swarmbus up profiles/rig/identify.toml` drives steps "
                  "and sweeps of alpha_d and gamma_v for a few minutes")


@dataclass(frozen=True)
class Commands:
    """The ``command`` topic as arrays: stamps (s), direction and pitch (rad), field on."""

    t_s: np.ndarray
    alpha_rad: np.ndarray
    gamma_rad: np.ndarray
    enabled: np.ndarray


@dataclass(frozen=True)
class Detections:
    """The ``swarm`` topic as arrays: stamps (s), centre (um), axis heading (rad, mod pi), lost."""

    t_s: np.ndarray
    x_um: np.ndarray
    y_um: np.ndarray
    heading_rad: np.ndarray
    lost: np.ndarray


@dataclass(frozen=True)
class FitOptions:
    """How the fit is done; the defaults suit a camera at any rate (see substep_s) and a few minutes of excitation."""

    #: Known structure, from the base profile's simulator: the pitch's stability limit (gamma_m_rad, and
    #: gamma_decay_rad above it), the head-tail symmetry (head_tail_symmetric, flip_margin_rad) and the mobility
    #: factor's correlation time (mobility_tau_s: how many independent values of it a recording holds, for the
    #: mobility std's error), and the effects the twin inherits: the flows (swirl_um_s, gradient_pull_um_s),
    #: the alignment loss and stiction band, the shape (bend, end exchange), the slip's correlation time.
    #: The fitted parameters' values in it are not used, nor its heading noise and slip bound (fitted; the
    #: slip only where the base has one).
    base: SwarmModel = field(default_factory=SwarmModel)
    #: The detections are of a ribbon as a camera sees it (the blob detector on frames, or a real rig), not of
    #: the swarm's reference point: the base's shape then moves the seen centre, by the bend (a turning ribbon
    #: lies on the arc its ends roll along, so its centre is seen inside the turn: bend_follow, bend_tau_s,
    #: length_um, modelled in the prediction) and by the end exchange (along the axis: end_exchange_um,
    #: end_tau_s, a known share of the errors' growth), which the fit must not take for diffusion.
    rendered: bool = False
    #: How much of the bend's offset the camera sees: the detected centre's move across the axis per kappa
    #: L^2 / 24, the centre line's mean (1); a wide ribbon's dark area and the pixels show less of it
    #: (:func:`.seen_bend.seen_bend_gain` measures it on the base's camera: 0.63 on the paper rig's).
    seen_bend_gain: float = 1.0
    #: Prediction window and the stride between window starts (s).
    horizon_s: float = 2.0
    stride_s: float = 0.5
    #: Integration substep of the fit (s); also the latency profile's grid step (the final fit refines it). The
    #: fit takes the nearest that divides the detection period (:func:`grid_substep`), so any camera rate works.
    substep_s: float = 0.02
    #: Each window's model starts this long before it (from the detection then) so that its speed and
    #: heading at the window's start are the model's own, not an assumed steady state (s).
    burn_in_s: float = 2.0
    #: The latency grid (s): the coarse profile first spans 0 to latency_span_s and, while its best point is its
    #: last, goes on by as much again, up to latency_max_s (with a grid ending at 0.6 s, a rig's 0.8-s delay
    #: from camera to field was read as 0.59 +- 0.03 s, and the lags took the rest).
    latency_span_s: float = 0.6
    latency_max_s: float = 2.0
    #: The last fraction of the recording is held out for the prediction check.
    holdout: float = 0.25
    #: Soft-L1 loss scale (um): residuals beyond it count linearly.
    f_scale_um: float = 10.0
    #: Weight of the detected axis (mod pi) beside the positions (um per rad; 0 = positions only). The axis
    #: turns as soon as a command acts, before the position shows it, so it tells the latency from the heading
    #: lag and pins the motion bias (the angle between axis and motion). None: estimated from the recording
    #: as the ratio of the position and axis errors' robust scales after a first fit, so that each counts by
    #: its own noise (a poorly detected axis weighs little); with the soft-L1 loss, axis errors far beyond
    #: their scale (a bent or misdetected ribbon) count linearly.
    axis_weight_um_per_rad: float | None = None
    #: Excitation the fit needs: seconds with the field on, distinct directions and pitch spread.
    min_driven_s: float = 30.0
    min_direction_spread_rad: float = 1.0
    min_pitch_std_rad: float = 0.05
    min_travel_um: float = 200.0
    #: The field-on time from which the recovery's tolerances hold (s): they are stated for the identification
    #: profile's 300 s; a shorter recording is fitted with a note saying so.
    full_driven_s: float = 240.0
    #: A known plant: the fitted parameters (NAMES' order) and the delay from stamp to action (s). The fit then
    #: reads only the noise beside them (the values of NOISE and the base's noise it measures with their errors,
    #: the model floors counted; no errors of the plant, no prediction check): how the fitter reads a twin's own recording for the seen-noise bias
    #: (:mod:`.seen_bias`). None: everything is fitted.
    held: tuple[tuple[float, ...], float] | None = None
    #: A seen ribbon's diffusion taken as known where its slip and end exchange are read (um/sqrt(s); None: read
    #: beside them). Read beside them, the diffusion takes what the fit's model leaves out of the errors and the
    #: slip's share with it (on 12 rendered paper-rig variants the slip read 16 % low); the fitter reads them
    #: again beside the diffusion its twins' bias corrected (:mod:`.seen_bias`).
    seen_diffusion_um_sqrt_s: float | None = None


@dataclass
class FitResult:
    """Identified plant: value and standard error per parameter, prediction errors on the held-out part."""

    values: dict[str, float]
    stderr: dict[str, float]
    #: RMS position error (um) of predictions on the held-out part: one detection ahead and horizon_s ahead,
    #: with the fitted model and with a constant-velocity baseline.
    prediction: dict[str, float]
    windows: int
    notes: list[str] = field(default_factory=list)
    #: The recording's detector's faults, for a twin's detector to have them too: the share of the frames it
    #: dropped (``dropped_share``), of its detections that were glitches (``glitch_share``) and their median
    #: distance off the swarm's track (``glitch_um``).
    detector: dict[str, float] = field(default_factory=dict)
    #: Where and when the fitted windows ran (None: not known), which decides how much of a drifting or
    #: spatially varying mobility their spread could show.
    track: MobilityTrack | None = None


@dataclass(frozen=True)
class MobilityTrack:
    """The start, middle and end of each fitted window: times (s, shape (W, 3)) and detected positions (um,
    (W, 3, 2)). Each window's speed factor is the mobility averaged over its stretch of the track."""

    t_s: np.ndarray
    xy_um: np.ndarray


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _axis_difference(a: np.ndarray) -> np.ndarray:
    """An angle between two axes (defined mod pi), in [-pi/2, pi/2)."""
    return np.remainder(a + 0.5 * np.pi, np.pi) - 0.5 * np.pi


@dataclass
class _Windows:
    """Window starts on the regular detection grid, with what the simulation of each needs."""

    t0: np.ndarray  # (W,) start times (s)
    x0: np.ndarray
    y0: np.ndarray
    h0: np.ndarray  # initial motion heading (rad)
    hb: np.ndarray  # motion heading at the start of the burn-in (rad)
    burn: int  # substeps of burn-in
    obs: np.ndarray  # (W, H, 2) detected positions at steps 1..H
    mask: np.ndarray  # (W, H) True where detected
    every: int  # substeps per detection period
    steps: int  # H
    axis: np.ndarray | None = None  # (W, H) detected axis (rad, mod pi) at steps 1..H, NaN where not detected
    scale: np.ndarray | None = None  # (W,) the mobility factor taken as known in each window (None: 1)
    doubtful: np.ndarray | None = None  # windows whose flip decisions the model makes near its threshold
    flip_shift: np.ndarray | None = None  # (W,) shift of each window's flip threshold (rad; None: 0)
    sure: np.ndarray | None = None  # (W,) the sense of the motion detected at the start stands out of the jitter

    def take(self, rows: np.ndarray, flip_shift: np.ndarray) -> _Windows:
        """These windows (repeated as ``rows`` says), each with its own shift of the flip threshold."""
        def sub(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[rows]
        return replace(self, t0=self.t0[rows], x0=self.x0[rows], y0=self.y0[rows], h0=self.h0[rows],
                       hb=self.hb[rows], obs=self.obs[rows], mask=self.mask[rows], axis=sub(self.axis),
                       scale=sub(self.scale), sure=sub(self.sure), doubtful=None, flip_shift=flip_shift)


def driven_s(cmd: Commands, det: Detections) -> float:
    """How long the field was on while the swarm was recorded (s; a gap between commands counts 1 s at most)."""
    ts = np.append(cmd.t_s, min(cmd.t_s[-1], det.t_s[-1]))
    return float(np.sum(np.clip(np.diff(ts), 0, 1.0)[cmd.enabled.astype(bool)]))


def short_recording_notes(driven: float, opt: FitOptions) -> list[str]:
    """A note on a recording with the field on for less than ``opt.full_driven_s``."""
    if driven >= opt.full_driven_s:
        return []
    return [f"the field was on for {driven:.0f} s of the recording: the recovery's tolerances are stated for the "
            f"identification profile's 300 s (on 150-s recordings the speed curve missed them on 3 plants in 40; "
            f"docs/twin.md, section 5), so record longer for values as good as those"]


#: A detection is a glitch when it lies this many robust standard deviations off its neighbours' track, and at
#: least GLITCH_MIN_UM (the detector took something else for the swarm: debris, another cluster, a reflection).
GLITCH_Z = 8.0
GLITCH_MIN_UM = 25.0
#: The neighbours on each side whose track a detection is held against.
GLITCH_NEIGHBOURS = 3


def glitches(t_s: np.ndarray, x_um: np.ndarray, y_um: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The detections (sorted by ``t_s``) that jump off their neighbours' track and back, and every detection's
    distance off that track (um; nan for the first and last few, which are not judged): each is held against
    the line through the GLITCH_NEIGHBOURS detections on either side (Theil-Sen: a slope and an offset that one
    glitch among them does not move), and flagged beyond GLITCH_Z robust standard deviations of all such
    residuals and GLITCH_MIN_UM. Left in, 1 % of detections 50-300 um off read plant 6000's diffusion 1.94
    um/sqrt(s) for 0.51, and 5 % its v_max 18 % high."""
    n, k = len(t_s), GLITCH_NEIGHBOURS
    out, off = np.zeros(n, bool), np.full(n, np.nan)
    if n < 2 * k + 10:
        return out, off
    offsets = np.r_[-k:0, 1:k + 1]
    centre = np.arange(k, n - k)
    near = centre[:, None] + offsets[None, :]
    a, b = np.triu_indices(len(offsets), 1)
    dt = t_s[near] - t_s[centre][:, None]  # (N, 2k) neighbours' times from the detection's
    residuals = []
    with np.errstate(divide="ignore", invalid="ignore"):  # a stamp written twice: no slope from that pair
        for p in (x_um, y_um):
            q = p[near]
            slope = np.nanmedian(np.where(dt[:, b] != dt[:, a], (q[:, b] - q[:, a]) / (dt[:, b] - dt[:, a]),
                                          np.nan), axis=1)
            residuals.append(p[centre] - np.median(q - slope[:, None] * dt, axis=1))
    r = np.stack(residuals, axis=1)
    scale = np.maximum(_mad_std(r, axis=0), 1e-9)
    off[centre] = np.hypot(*r.T)
    out[centre] = (np.hypot(*(r / scale).T) > GLITCH_Z) & (off[centre] > GLITCH_MIN_UM)
    return out, off


def detector_faults(t_s: np.ndarray, flagged: np.ndarray, off_um: np.ndarray) -> dict[str, float]:
    """The detector's faults as :attr:`FitResult.detector` has them, from all the detections' stamps ``t_s``
    (sorted; lost ones too, which were published) and :func:`glitches` of the seen ones: the share of the
    frames of the camera's grid, from the first detection to the last, that have none."""
    origin, period = frame_grid(t_s)
    frames = np.unique(np.rint((t_s - origin) / period))
    dropped = 1.0 - len(frames) / float(frames[-1] - frames[0] + 1.0) if len(frames) > 1 else 0.0
    return {"dropped_share": round(float(dropped), 4), "glitch_share": round(float(flagged.mean()), 4),
            "glitch_um": round(float(np.median(off_um[flagged])), 1) if flagged.any() else 0.0}


def glitch_notes(flagged: int, seen: int) -> list[str]:
    """What the fit says of the glitches it left out."""
    if not flagged:
        return []
    return [f"{flagged} of the {seen} detections ({flagged / seen:.1%}) jumped off the swarm's track and back (by "
            f"over {GLITCH_MIN_UM:g} um and {GLITCH_Z:g} robust standard deviations) and were left out: the "
            f"detector took something else for the swarm there"]


def check_inputs(cmd: Commands, det: Detections, opt: FitOptions) -> None:
    """Raise a clear error when the recording cannot identify the plant."""
    if len(cmd.t_s) == 0:
        raise SwarmbusError(f"the recording has no command messages, so there is nothing the swarm answered to; "
                            f"{RECORD_INSTEAD}, with the recorder on (the command and swarm topics are needed).")
    seen = ~det.lost
    if int(seen.sum()) < 20:
        raise SwarmbusError(f"the recording has {int(seen.sum())} swarm detections (not lost); at least 20 are "
                            f"needed and a few minutes' worth for a useful fit; {RECORD_INSTEAD}.")
    on = cmd.enabled.astype(bool)
    driven = driven_s(cmd, det)
    problems = []
    if driven < opt.min_driven_s:
        problems.append(f"the field was on for {driven:.0f} s (at least {opt.min_driven_s:.0f} s needed)")
    if on.any():
        a = cmd.alpha_rad[on]
        spread = float(np.hypot(np.cos(2 * a).std(), np.sin(2 * a).std()))  # axis directions, mod pi
        if spread < opt.min_direction_spread_rad * 0.5:
            problems.append(f"the direction alpha_d hardly changed (circular spread {spread:.2f}; turns in "
                            f"several directions are needed for the heading response)")
        if float(np.std(cmd.gamma_rad[on])) < opt.min_pitch_std_rad:
            problems.append(f"the pitch gamma_v hardly changed (std {np.std(cmd.gamma_rad[on]):.3f} rad, at "
                            f"least {opt.min_pitch_std_rad} rad needed for the speed curve)")
    x, y = det.x_um[seen], det.y_um[seen]
    travel = float(np.sum(np.hypot(np.diff(x), np.diff(y)))) if len(x) > 1 else 0.0
    if travel < opt.min_travel_um:
        problems.append(f"the swarm moved {travel:.0f} um in all (at least {opt.min_travel_um:.0f} um needed)")
    if problems:
        raise SwarmbusError("the recording has too little excitation to identify the plant: " + "; ".join(problems)
                            + f". {RECORD_INSTEAD[0].upper()}{RECORD_INSTEAD[1:]}.")


def model_theta(model: SwarmModel) -> np.ndarray:
    """A swarm model's values of the parameters fitted by least squares, in NAMES' order (an unlimited turn
    rate, 0, at its upper bound): the point at which the diagnostic tools evaluate the fit's model."""
    turn = model.max_turn_rate_rad_s if model.max_turn_rate_rad_s > 0 else float(UPPER[1])
    return np.array([model.tau_heading_s, turn, model.v_max_um_s, model.speed_exponent, model.tau_speed_s,
                     model.motion_bias_rad, model.drift_um_s[0], model.drift_um_s[1]])


def frame_grid(t_s: np.ndarray) -> tuple[float, float]:
    """The camera's frame grid under the detection stamps ``t_s`` (sorted, s): its origin and period (s), every
    detection near origin + k period for a whole k.

    The period counts the stamps' differences as whole multiples of the smallest common one, so that frames the
    detector dropped (a busy detector keeps every second or third frame) do not lengthen it: the differences'
    median alone read 0.2 s for a 10-fps camera with 60 % of its frames dropped, and half the detections fell
    off its grid. Where the stamps wander about their frames (a PC stamping frames as they arrive), the grid is
    a least-squares line through them, fitted over a span doubled from 64 frames: a median period's error of a
    ten-thousandth moves the last of 3000 frames by a third of a period, off the grid."""
    if len(t_s) < 2:
        return (float(t_s[0]) if len(t_s) else 0.0), 0.1
    dt = np.diff(t_s)
    dt = dt[dt > 0.1 * np.median(dt)]  # not stamps twice over a frame
    if not len(dt):
        return float(t_s[0]), 0.1
    period = float(np.quantile(dt, 0.1))
    for _ in range(3):
        period = float(np.median(dt / np.maximum(1.0, np.rint(dt / period))))
    origin = float(t_s[0])
    k = np.rint((t_s - origin) / period)
    if np.max(np.abs(t_s - origin - k * period)) <= 1e-3 * period:
        return origin, period
    span = 64
    while True:
        near = t_s <= origin + span * period
        k = np.rint((t_s[near] - origin) / period)
        on = np.abs(t_s[near] - origin - k * period) < period / 3
        if on.sum() >= 2 and np.ptp(k[on]) > 0:
            period, origin = (float(v) for v in np.polyfit(k[on], t_s[near][on], 1))
        if near.all():
            return origin, period
        span *= 2


def _period(det: Detections) -> float:
    return frame_grid(det.t_s)[1]


def grid_substep(period_s: float, substep_s: float) -> float:
    """The integration substep nearest ``substep_s`` that divides the detection period ``period_s``, so that the
    model's steps land on the detections: a 20-fps camera's 0.05 s is 2.5 substeps of 0.02 s, and the windows'
    model ran 0.04 s per detection, 20 % slow (v_max read 15-19 % low, the latency 0.16-0.21 s long)."""
    every = max(1, round(period_s / substep_s))
    return substep_s if math.isclose(every * substep_s, period_s, rel_tol=1e-6) else period_s / every


def _windows(cmd: Commands, det: Detections, opt: FitOptions, t_from: float, t_to: float, horizon_s: float,
             stride_s: float) -> _Windows:
    """Windows starting at detections within [t_from, t_to - horizon_s] on the regular detection grid."""
    t_first, period = frame_grid(det.t_s)
    every = max(1, int(round(period / opt.substep_s)))
    steps = max(1, int(round(horizon_s / period)))
    # detections on the frame grid (nearest, within a third of a period)
    k = np.rint((det.t_s - t_first) / period).astype(int)
    ok = (np.abs(det.t_s - (t_first + k * period)) < period / 3) & (k >= 0) & ~det.lost.astype(bool)
    n = int(k.max()) + 1 if len(k) else 0
    gx, gy, gh = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    gx[k[ok]], gy[k[ok]], gh[k[ok]] = det.x_um[ok], det.y_um[ok], det.heading_rad[ok]
    stride = max(1, int(round(stride_s / period)))
    starts = [i for i in range(0, n - steps, stride)
              if t_from <= t_first + i * period <= t_to - horizon_s and not math.isnan(gx[i])]
    burn_steps = int(round(opt.burn_in_s / period))
    burn = burn_steps * every
    starts = [i for i in starts if i >= burn_steps]
    if not starts:
        return _Windows(*(np.zeros(0),) * 6, np.zeros((0, steps, 2)), np.zeros((0, steps), bool), every, steps,
                        burn)
    s = np.array(starts)
    idx = s[:, None] + np.arange(1, steps + 1)[None, :]
    obs = np.stack([gx[idx], gy[idx]], axis=-1)
    mask = ~np.isnan(obs[..., 0])
    t0 = t_first + s * period
    look = max(2, int(round(0.5 / period)))

    def in_motion_sense(i: np.ndarray, ahead: int, undetected: np.ndarray | None) -> np.ndarray:
        """The detected axis at grid points ``i`` in the sense within pi/2 of the net displacement over the
        next ``ahead`` detections, else of the command in effect (a ribbon keeps its sense up to pi/2 + the flip
        margin off the command, so the command's sense is wrong in mid-turn); where no axis was detected,
        ``undetected`` (None: that motion's direction)."""
        dx, dy = np.nan_to_num(gx[i + ahead] - gx[i]), np.nan_to_num(gy[i + ahead] - gy[i])
        ci = np.clip(np.searchsorted(cmd.t_s, t_first + i * period, side="right") - 1, 0, len(cmd.t_s) - 1)
        ref = np.where(np.hypot(dx, dy) > 2.0, np.arctan2(dy, dx), cmd.alpha_rad[ci])
        axis = np.where(np.isnan(gh[i]), ref if undetected is None else undetected, gh[i])
        return np.where(np.cos(ref - axis) >= 0, axis, axis + np.pi)

    ahead = min(steps, look)
    h0 = in_motion_sense(s, ahead, None)
    # at the burn-in's start by the same rule, so the model's burn-in does not roll the other way
    hb = in_motion_sense(s - burn_steps, min(burn_steps, look), h0)
    along = np.nan_to_num(gx[s + ahead] - gx[s]) * np.cos(h0) + np.nan_to_num(gy[s + ahead] - gy[s]) * np.sin(h0)
    sure = np.abs(along) > max(SENSE_Z * math.sqrt(2.0) * _jitter_guess(gx, gy), 2.0)
    return _Windows(t0, gx[s], gy[s], _wrap(h0), _wrap(hb), burn, np.nan_to_num(obs), mask, every, steps, gh[idx],
                    sure=sure)


def _jitter_guess(gx: np.ndarray, gy: np.ndarray) -> float:
    """The detection jitter (um) from the positions' second differences on the detection grid (6 jitter^2 per
    axis where the motion is smooth), by their median absolute deviation: before any fit, to tell a detected
    motion from the jitter."""
    d2 = np.concatenate([np.diff(gx, 2), np.diff(gy, 2)])
    d2 = d2[~np.isnan(d2)]
    return float(_mad_std(d2)) / math.sqrt(6.0) if len(d2) else 0.0


def _mad_std(a: np.ndarray, axis: int | None = None) -> np.ndarray:
    """The robust standard deviation: 1.4826 median absolute deviations (a Gaussian's std)."""
    return 1.4826 * np.median(np.abs(a - np.median(a, axis=axis)), axis=axis)


def _drives(cmd: Commands, win: _Windows, latency_s: float, substep_s: float) -> tuple[np.ndarray, ...]:
    """(W, N) arrays of alpha, gamma and field-on at each substep of each window, commands delayed, and the
    fraction of each substep after the last command switch inside it (1 where none switches).

    A latency that is not a whole number of substeps puts a switch inside a substep; the simulation then
    splits that substep at the switch (the command before it, that is the previous substep's, then the new
    one), so the prediction, and the fit's cost, is continuous in the latency."""
    n = win.burn + win.steps * win.every
    t = win.t0[:, None] + substep_s * (np.arange(n)[None, :] - win.burn)
    eff = cmd.t_s + latency_s
    # the command in effect at the substep's end, and whether another one was at its start
    i = np.searchsorted(eff, t + substep_s - 1e-9, side="right") - 1
    i0 = np.searchsorted(eff, t + 1e-9, side="right") - 1
    ic = np.clip(i, 0, len(cmd.t_s) - 1)
    on = (i >= 0) & cmd.enabled.astype(bool)[ic]
    frac = np.where(i != i0, np.clip((t + substep_s - eff[ic]) / substep_s, 0.0, 1.0), 1.0)
    return cmd.alpha_rad[ic], cmd.gamma_rad[ic], on, frac


def simulate(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> np.ndarray:
    """Predicted positions (W, H, 2) of every window for parameters ``theta`` (in the order of NAMES), or
    (K, W, H, 2) for K parameter sets ``theta`` (K, 8) at once (one pass: the finite-difference Jacobian)."""
    return trajectory(theta, drives, win, opt)[..., :2]


def seen_offset(kappa: np.ndarray, heading: np.ndarray, length_um: float,
                gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The seen centre's offset (um, x and y) from the reference point of a ribbon of curvature ``kappa`` (1/um,
    positive bending to the left of ``heading``): ``gain`` times the mean of an arc's points through the
    reference point, kappa L^2 / 24 to the left (to second order in kappa L); see FitOptions.seen_bend_gain."""
    d = gain * kappa * length_um ** 2 / 24.0
    return -d * np.sin(heading), d * np.cos(heading)


def trajectory(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> np.ndarray:
    """As :func:`simulate`, with the predicted axis (rad) as a third channel: (W, H, 3) or (K, W, H, 3). With
    ``opt.rendered`` the positions are of the centre as the camera sees it, the bend's offset included.

    Whether a ribbon commanded about pi/2 + the flip margin off its motion reverses or turns is decided by a
    few hundredths of a radian of heading, less than the detected axis and the heading noise tell: in the
    doubtful windows the prediction is that of the flip threshold, or of it FLIP_SLACK_RAD earlier or later,
    whichever the window's detections fit best (a window's outcome otherwise pulls the latency to put the
    model's heading on the right side of the threshold at that moment)."""
    if win.doubtful is None or not len(win.doubtful):
        return _trajectory(theta, drives, win, opt)
    w, f = len(win.t0), win.doubtful
    rows = np.concatenate([np.arange(w), f, f])
    shift = np.concatenate([np.zeros(w), np.full(len(f), -FLIP_SLACK_RAD), np.full(len(f), FLIP_SLACK_RAD)])
    wide = win.take(rows, shift)
    out = _trajectory(theta, tuple(d[rows] for d in drives), wide, opt)
    cost = _window_losses(out, wide, opt)  # (..., W + 2F)
    options = np.stack([f, w + np.arange(len(f)), w + len(f) + np.arange(len(f))])  # (3, F) rows per window
    best = options[np.argmin(cost[..., options], axis=-2), np.arange(len(f))]  # (..., F)
    chosen = out[np.arange(len(out))[:, None], best] if out.ndim == 4 else out[best]
    out = out[..., :w, :, :].copy()
    out[..., f, :, :] = chosen
    return out


def _trajectory(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
                near: np.ndarray | None = None, kick: np.ndarray | None = None, near_from: int | None = None,
                slack: float = FLIP_SLACK_RAD, curvature: np.ndarray | None = None) -> np.ndarray:
    """:func:`trajectory` with every window's flip threshold as it is; with ``near`` ((W,) bool), marks the
    windows in which a flip decision comes within ``slack`` of the threshold (from the substep ``near_from`` on,
    by default the window's start); with ``kick`` (rows, N), adds it to the heading in each substep of the
    window with the field on, as the simulator adds its heading noise (the turn cap then bounds the heading's
    answer to it too); with ``curvature`` ((W, H + 1), one parameter set), fills in the ribbon's curvature
    (1/um) at each window's start and at its steps."""
    th = np.atleast_2d(np.asarray(theta, float))
    k_sets, w = th.shape[0], len(win.x0)
    # one row per (parameter set, window): the parameters repeated per window, the windows tiled per set
    tau_h, rate, v_max, _, tau_v, bias, fx, fy = (np.repeat(th[:, j], w) for j in range(th.shape[1]))
    if win.scale is not None:
        v_max = v_max * np.tile(win.scale, k_sets)
    alpha, gamma, on, frac = (np.tile(d, (k_sets, 1)) for d in drives) if k_sets > 1 else drives
    x0, y0, h0, hb = (np.tile(a, k_sets) for a in (win.x0, win.y0, win.h0, win.hb))
    h = opt.substep_s
    kh, kv = 1.0 - np.exp(-h / tau_h), 1.0 - np.exp(-h / tau_v)
    gm, decay = opt.base.gamma_m_rad, opt.base.gamma_decay_rad

    # the commanded speed and the heading gain at every substep at once (zero with the field off); the speed
    # curve's shape is found once per exponent on the windows' pitches, which the parameter sets share
    pitch = np.abs(drives[1])
    shapes = {e: np.where(pitch <= gm, np.minimum(pitch / gm, 1.0) ** np.full((len(pitch), 1), e),
                          np.exp(-np.maximum(pitch - gm, 0.0) / decay)) for e in np.unique(th[:, 3])}
    shape = np.concatenate([shapes[e] for e in th[:, 3]]) if k_sets > 1 else shapes[th[0, 3]]
    v_cmd = np.where(on, np.sign(gamma) * (v_max[:, None] * shape), 0.0)
    gain = np.where(on, kh[:, None], 0.0)
    x, y, hd = x0.copy(), y0.copy(), hb.copy()
    v = v_cmd[:, 0].copy() if len(x) else x.copy()
    bend = opt.rendered and opt.base.bend_follow > 0
    flows = bool(opt.base.swirl_um_s or opt.base.gradient_pull_um_s)
    # the ribbon's curvature (1/um), as the simulator's shape dynamics bend it; in the window it follows a shadow
    # of the heading that the window's start does not reset to the detected axis (whose errors would bend it)
    kappa, hs = np.zeros(len(x)), None
    bend_limit = 1.5 / opt.base.length_um
    out = np.empty((len(x), win.steps, 3))
    flip_at = 0.5 * np.pi + opt.base.flip_margin_rad
    if win.flip_shift is not None:
        flip_at = flip_at + np.tile(win.flip_shift, k_sets)
    in_window = False
    split = np.flatnonzero((frac < 1.0).any(axis=0)) if frac.size else np.zeros(0, int)
    split = set(split[split > 0].tolist())
    loss, band = opt.base.alignment_speed_loss, opt.base.turn_deadband_rad

    def stuck(off: np.ndarray) -> np.ndarray:
        """The heading error the turn acts on: less the base's stiction band."""
        return np.sign(off) * np.maximum(np.abs(off) - band, 0.0) if band > 0 else off

    def bent(kappa: np.ndarray, turn: np.ndarray, dt: float | np.ndarray) -> np.ndarray:
        """The curvature after a substep's ``turn``: toward the turn rate over the speed, low-passed."""
        target = np.clip(opt.base.bend_follow * turn / np.maximum(dt, 1e-9) / np.maximum(np.abs(v), 5.0),
                         -bend_limit, bend_limit)
        return kappa + (target - kappa) * (1.0 - np.exp(-dt / opt.base.bend_tau_s))

    def flipped(hd: np.ndarray, a: np.ndarray, field_on: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The heading and its error to direction a after the head-tail flip, and where it flipped (None: nowhere)."""
        off = _wrap(a - hd)
        if not opt.base.head_tail_symmetric:
            return hd, off, None
        flip = field_on & (np.abs(off) > flip_at)
        if not flip.any():
            return hd, off, None
        return np.where(flip, hd + np.pi, hd), np.where(flip, _wrap(off - np.pi), off), flip

    def capped_turn(off: np.ndarray, g: np.ndarray, cap: np.ndarray | float) -> np.ndarray:
        return np.minimum(np.maximum(stuck(off) * g, -cap), cap)

    def advance(a: np.ndarray, field_on: np.ndarray, g: np.ndarray, v_target: np.ndarray, cap: np.ndarray,
                k_v: np.ndarray, dt: float | np.ndarray) -> None:
        """One (partial) substep of length dt toward direction a: flip, capped turn, speed lag, motion, bend."""
        nonlocal x, y, hd, v, hs, kappa
        if near is not None and marking:
            near[:] |= field_on & (np.abs(np.abs(_wrap(a - hd)) - flip_at) < slack)
        hd, off, flip = flipped(hd, a, field_on)
        if flip is not None:
            v = np.where(flip, -v, v)
            if bend and hs is None:
                kappa = np.where(flip, -kappa, kappa)
        if loss:  # a ribbon rolled off its axis loses speed (the base's alignment loss)
            v_target = v_target * (1.0 - loss * (1.0 - np.maximum(np.cos(off), 0.0)))
        turn = capped_turn(off, g, cap)
        hd = hd + turn
        v = v + (v_target - v) * k_v
        mv = hd + bias
        x = x + (v * np.cos(mv) + fx + flow[0]) * dt
        y = y + (v * np.sin(mv) + fy + flow[1]) * dt
        if not bend:
            return
        if hs is not None:  # in the window: the shadow heading, not reset to the detected axis, bends the ribbon
            hs, off, flip = flipped(hs, a, field_on)
            if flip is not None:
                kappa = np.where(flip, -kappa, kappa)
            turn = capped_turn(off, g, cap)
            hs = hs + turn
        kappa = bent(kappa, turn, dt)

    full_cap = rate * h
    flow: tuple[np.ndarray | float, np.ndarray | float] = (0.0, 0.0)
    for i in range(alpha.shape[1]):
        marking = i >= (win.burn if near_from is None else near_from)
        if i == win.burn:
            if curvature is not None:
                curvature[:, 0] = kappa
            # the window starts: position and axis as detected; the rolling sense (the axis is mod pi) that of
            # the detected motion where it stands out of the jitter (the model's speed then turned to it), else
            # the model's own: between flips a ribbon keeps its sense, which the burn-in has followed
            agree = np.cos(hd - h0) >= 0
            sure = np.tile(win.sure, k_sets) if win.sure is not None else np.zeros(len(agree), bool)
            v = np.where(agree | ~sure, v, -v)
            h0 = np.where(agree | sure, h0, h0 + np.pi)
            in_window = True
            if bend:  # the bend's shadow heading goes on; the reference point is behind the seen centre
                hs = hd.copy()
                ox, oy = seen_offset(kappa, hs, opt.base.length_um, opt.seen_bend_gain)
                x, y, hd = x0 - ox, y0 - oy, h0.copy()
            else:
                x, y, hd = x0.copy(), y0.copy(), h0.copy()
        if flows and i % win.every == 0:
            # the base's cellular flow and gradient pull (known structure beside the fitted uniform drift),
            # once a detection period: the swarm moves a few um in one, the cells are hundreds across
            sx, sy = opt.base.swirl(x, y)
            gx, gy = opt.base.gradient(x, y)
            flow = (sx + gx, sy + gy)
        # the heading noise's kick, half before the substep's turn and half after: its deviation then relaxes
        # with the lag as the continuous law does (stationary sigma^2 tau / 2 within 1 % at h / tau = 0.1, where
        # the whole kick after the turn, as the simulator adds it in its shorter substeps, gave 10 % more)
        half = np.where(on[:, i], 0.5 * kick[:, i], 0.0) if kick is not None and in_window else None
        if half is not None:
            hd = hd + half
        if i in split:
            # a command switches inside this substep: the previous command until the switch, the new one after
            f = frac[:, i]
            before = (1.0 - f) * h
            advance(alpha[:, i - 1], on[:, i - 1] & (f < 1.0), np.where(on[:, i - 1], 1.0 - np.exp(-before / tau_h), 0.0),
                    v_cmd[:, i - 1], rate * before, 1.0 - np.exp(-before / tau_v), before)
            after = f * h
            advance(alpha[:, i], on[:, i], np.where(on[:, i], 1.0 - np.exp(-after / tau_h), 0.0), v_cmd[:, i],
                    rate * after, 1.0 - np.exp(-after / tau_v), after)
        else:
            advance(alpha[:, i], on[:, i], gain[:, i], v_cmd[:, i], full_cap, kv, h)
        if half is not None:
            hd = hd + half
        k = i + 1 - win.burn
        if k > 0 and k % win.every == 0:
            j = k // win.every - 1
            out[:, j, 0], out[:, j, 1], out[:, j, 2] = x, y, hd
            if curvature is not None:
                curvature[:, j + 1] = kappa
            if bend:  # the centre as seen, inside the turn
                ox, oy = seen_offset(kappa, hs, opt.base.length_um, opt.seen_bend_gain)
                out[:, j, 0] += ox
                out[:, j, 1] += oy
    out = out.reshape(k_sets, w, win.steps, 3)
    return out if np.ndim(theta) == 2 else out[0]


def _stacked(traj: np.ndarray, win: _Windows, opt: FitOptions) -> np.ndarray:
    """Residuals (..., W, H, 3) of trajectories: position errors (um) and the axis error (mod pi) in um."""
    r = np.empty(traj.shape)
    r[..., :2] = (traj[..., :2] - win.obs) * win.mask[..., None]
    # before the weight is estimated (the first fit), 20 um/rad: a 0.1 rad axis error level with 2 um
    weight = 20.0 if opt.axis_weight_um_per_rad is None else opt.axis_weight_um_per_rad
    if win.axis is None or weight <= 0:
        r[..., 2] = 0.0
    else:
        seen = ~np.isnan(win.axis)
        d = _axis_difference(traj[..., 2] - np.nan_to_num(win.axis))
        r[..., 2] = np.where(seen, d, 0.0) * weight
    return r


def _with_doubtful(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> _Windows:
    """``win`` with its doubtful windows marked: those where the model at ``theta`` decides a flip near its
    threshold."""
    if not opt.base.head_tail_symmetric or not len(win.t0):
        return win
    near = np.zeros(len(win.t0), bool)
    _trajectory(theta, drives, win, opt, near)
    return replace(win, doubtful=np.flatnonzero(near))


def _residuals(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> np.ndarray:
    return _stacked(trajectory(theta, drives, win, opt), win, opt).reshape(-1)


def _jacobian(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> np.ndarray:
    """Forward differences (relative step 1e-3, as scipy's 2-point scheme, stepping back at an upper bound),
    all parameters in one batched simulation: some five times faster than one simulation per parameter."""
    step = 1e-3 * np.where(theta >= 0, 1.0, -1.0) * np.maximum(1.0, np.abs(theta))
    step = np.where(theta + step > UPPER, -np.abs(step), step)
    sets = np.vstack([theta, theta + np.diag(step)])
    r = _stacked(trajectory(sets, drives, win, opt), win, opt).reshape(len(sets), -1)
    return ((r[1:] - r[0]) / step[:, None]).T


def _initial(opt: FitOptions) -> list[np.ndarray]:
    """Starts of the first fit: a fast turn and a slow, capped one (from a fast start alone the first fit can
    slide to a heading lag at its bound with a turn cap that hardly binds, a basin the later steps keep)."""
    return [np.array([0.3, 2.0, 40.0, 1.0, 0.4, 0.0, 0.0, 0.0]), np.array([0.3, 0.5, 40.0, 1.0, 0.4, 0.0, 0.0, 0.0])]


def _solve(theta0: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
           max_nfev: int) -> tuple[np.ndarray, float, np.ndarray]:
    res = least_squares(_residuals, np.clip(theta0, LOWER + 1e-9, UPPER - 1e-9), jac=_jacobian,
                        args=(drives, win, opt), bounds=(LOWER, UPPER), loss="soft_l1", f_scale=opt.f_scale_um,
                        x_scale="jac", max_nfev=max_nfev)
    return res.x, float(2.0 * res.cost), res.jac


def _residuals_with_latency(p: np.ndarray, cmd: Commands, win: _Windows, opt: FitOptions) -> np.ndarray:
    return _residuals(p[:-1], _drives(cmd, win, float(p[-1]), opt.substep_s), win, opt)


def _jacobian_with_latency(p: np.ndarray, cmd: Commands, win: _Windows, opt: FitOptions) -> np.ndarray:
    """As :func:`_jacobian`, with a last column for the latency: a forward difference of a tenth of a substep
    (the split substeps make the residuals continuous in it)."""
    theta, lat = p[:-1], float(p[-1])
    drives = _drives(cmd, win, lat, opt.substep_s)
    step = 0.1 * opt.substep_s
    r0 = _residuals(theta, drives, win, opt)
    r1 = _residuals(theta, _drives(cmd, win, lat + step, opt.substep_s), win, opt)
    return np.hstack([_jacobian(theta, drives, win, opt), ((r1 - r0) / step)[:, None]])


def _solve_with_latency(theta0: np.ndarray, latency: float, cmd: Commands, win: _Windows, opt: FitOptions,
                        max_nfev: int) -> tuple[np.ndarray, float, np.ndarray]:
    """The parameters and the latency fitted together, the latency within ``LATENCY_REACH`` substeps of the
    profile's best grid point (the profile has found its basin; inside it the trust region slides along the
    valley in which the latency trades against the lags). Returns theta, the latency and the Jacobian (the
    latency's column last)."""
    reach = LATENCY_REACH * opt.substep_s
    lo, hi = max(0.0, latency - reach), min(opt.latency_max_s, latency + reach)
    p0 = np.append(np.clip(theta0, LOWER + 1e-9, UPPER - 1e-9), np.clip(latency, lo + 1e-9, hi - 1e-9))
    res = least_squares(_residuals_with_latency, p0, jac=_jacobian_with_latency, args=(cmd, win, opt),
                        bounds=(np.append(LOWER, lo), np.append(UPPER, hi)), loss="soft_l1",
                        f_scale=opt.f_scale_um, x_scale="jac", max_nfev=max_nfev)
    return res.x[:-1], float(res.x[-1]), res.jac


def _axis_weight(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> float:
    """Um per rad that puts the axis errors level with the position errors: the ratio of their robust scales
    (median absolute errors), within 5-500. A poorly detected axis so weighs little."""
    traj = trajectory(theta, drives, win, opt)
    pos = np.abs(traj[..., :2] - win.obs)[win.mask]
    if win.axis is None or not pos.size:
        return 0.0
    seen = ~np.isnan(win.axis)
    ax = np.abs(_axis_difference(traj[..., 2] - np.nan_to_num(win.axis)))[seen]
    if not ax.size:
        return 0.0
    return float(np.clip(np.median(pos) / max(float(np.median(ax)), 1e-6), 5.0, 500.0))


def _soft_l1(r: np.ndarray, opt: FitOptions) -> np.ndarray:
    """The fit's soft-L1 loss of each residual, over 2 f_scale^2 (least_squares' rho at f_scale)."""
    return np.sqrt(1.0 + (r / opt.f_scale_um) ** 2) - 1.0


def _cost_at(theta: np.ndarray, cmd: Commands, win: _Windows, opt: FitOptions, latency: float) -> float:
    r = _residuals(theta, _drives(cmd, win, latency, opt.substep_s), win, opt)
    return float(np.sum(2.0 * _soft_l1(r, opt)) * opt.f_scale_um ** 2)


def _window_losses(traj: np.ndarray, win: _Windows, opt: FitOptions) -> np.ndarray:
    """(..., W) each window's share of the fit's robust loss for trajectories ``traj`` (in f_scale^2 / 2)."""
    return np.sum(_soft_l1(_stacked(traj, win, opt), opt), axis=(-2, -1))


def _coarse_latency(theta: np.ndarray, cmd: Commands, win: _Windows, opt: FitOptions) -> float:
    """The latency of least cost at ``theta`` on a grid of every second substep: from 0 to latency_span_s and on
    by as much again while the best point is the grid's last, up to latency_max_s."""
    step = 2 * opt.substep_s
    grid = np.arange(0.0, opt.latency_span_s + 1e-9, step)
    costs = [_cost_at(theta, cmd, win, opt, float(lat)) for lat in grid]
    while int(np.argmin(costs)) == len(grid) - 1 and grid[-1] + step <= opt.latency_max_s + 1e-9:
        more = np.arange(grid[-1] + step, min(grid[-1] + opt.latency_span_s, opt.latency_max_s) + 1e-9, step)
        costs += [_cost_at(theta, cmd, win, opt, float(lat)) for lat in more]
        grid = np.append(grid, more)
    return float(grid[int(np.argmin(costs))])


def _sandwich(jac: np.ndarray, resid: np.ndarray, win: _Windows, block_s: float) -> np.ndarray:
    """Cluster-robust standard errors, one cluster the windows starting within one block of ``block_s``: windows
    that start closer than their burn-in and horizon share detections, so their errors are not independent."""
    w, per = len(win.t0), 3 * win.steps
    bread = np.linalg.pinv(jac.T @ jac)
    g = (jac * resid[:, None]).reshape(w, per, -1).sum(axis=1)
    block = np.floor((win.t0 - win.t0[0]) / block_s).astype(int)
    g = np.stack([np.bincount(block, weights=col) for col in g.T], axis=1)
    g = g[np.any(g != 0, axis=1)]
    c = len(g)
    cov = bread @ (g.T @ g) @ bread * (c / max(c - 1, 1))
    return np.sqrt(np.clip(np.diag(cov), 0.0, None))


def _latency_stderr(grid: np.ndarray, costs: np.ndarray, n_resid: int, steps: int) -> float:
    """From the curvature of the latency profile near its minimum, inflated for the windows' correlation (the
    sandwich's error of the joint fit is several times smaller than the errors seen on known plants)."""
    i = int(np.argmin(costs))
    lo, hi = max(i - 2, 0), min(i + 3, len(grid))
    step = float(grid[1] - grid[0]) if len(grid) > 1 else 0.02
    if hi - lo < 3:
        return step
    c2 = np.polyfit(grid[lo:hi], costs[lo:hi], 2)[0]
    if c2 <= 0:
        return step
    s2 = costs[i] / max(n_resid, 1)
    return math.sqrt(2.0 * s2 / (2.0 * c2)) * math.sqrt(2.0 * steps)


def latency_block_spread(grid: np.ndarray, window_costs: np.ndarray, block: np.ndarray) -> float | None:
    """The spread of the latency profile's minimum over block-bootstrap resamples of the windows (None: too few
    blocks): ``window_costs`` (G, W) holds each window's cost at each grid point, the parameters refitted there
    on all windows. Where a few windows carry the profile's preference (a flip or a capped turn under heading
    noise), a resample without them moves the minimum, which the profile's curvature alone does not show."""

    def read(rows: np.ndarray) -> float:
        c = window_costs[:, rows].sum(axis=1)
        i = int(np.argmin(c))
        lo, hi = max(i - 2, 0), min(i + 3, len(grid))
        if hi - lo < 3:
            return float(grid[i])
        a, b, _ = np.polyfit(grid[lo:hi], c[lo:hi], 2)
        return float(np.clip(-b / (2.0 * a), grid[lo], grid[hi - 1])) if a > 0 else float(grid[i])

    draws = _block_draws(block, read)
    return None if draws is None else float(np.std(draws, ddof=1))


def latency_trade(grid: np.ndarray, thetas: np.ndarray, best: int) -> np.ndarray:
    """How each parameter moves with the latency along its profile (per s): the least-squares slope of the
    parameters refitted at the grid points within two of the ``best`` one. The latency's error comes from that
    profile, several times the joint fit's sandwich's, so each parameter's error also holds its slope times the
    latency's error: a heading lag traded against the latency (plant 1008: 0.55 s for 0.68 beside 0.21 s for
    0.10, z -6.1) is otherwise printed as known to the sandwich's few per cent."""
    near = slice(max(best - 2, 0), min(best + 3, len(grid)))
    x, y = grid[near], thetas[near]
    if len(x) < 3:
        return np.zeros(thetas.shape[1])
    x = x - x.mean()
    return (x @ (y - y.mean(axis=0))) / (x @ x)


def _jitter(theta: np.ndarray, cmd: Commands, det: Detections, opt: FitOptions, latency: float, t_from: float,
            t_to: float) -> tuple[float, float, float]:
    """The detection jitter (um per axis) and its standard error (:func:`position_jitter`), and the detected
    axis's jitter (rad; nan where no axis is detected), from the prediction errors of detections 1 to
    ``JITTER_GAPS`` frames apart.

    The position jitter leaves out the windows after a flip the model decided near its threshold (within
    JITTER_FLIP_SLACK_RAD, in the three speed lags before the window or in it): a flip reverses the speed
    through 0 with the speed lag, so where the swarm flipped at another moment than the model (its heading noise
    decides a flip near the threshold) the model's speed is off for a few detections, a share of the errors
    that decays over a lag or two and that the slow lags cannot tell from jitter (plant 6302, 0.53 um of jitter
    beside 0.28 rad/sqrt(s) of heading noise and a 0.34 rad/s turn cap: -14.6 %, leaving out 12 % of the
    windows -10.5 %; 6326, alike: -14.4 %, now -4.3 %; on 24 other plants the mean absolute error stayed at
    2.1-2.2 %)."""
    period = _period(det)
    win = _windows(cmd, det, opt, t_from, t_to, JITTER_GAPS * period, period)
    if len(win.t0) < 10:
        return 0.0, math.inf, math.nan
    drives = _drives(cmd, win, latency, opt.substep_s)
    traj = trajectory(theta, drives, win, opt)
    d = win.obs - traj[..., :2]  # (W, G, 2): x_{k+g} - predicted, the start being x_k as detected
    frame = np.rint((win.t0 - win.t0[0]) / period).astype(int)
    near = np.zeros(len(win.t0), bool)
    if opt.base.head_tail_symmetric:
        back = int(round(3.0 * float(theta[4]) / opt.substep_s))
        _trajectory(theta, drives, win, opt, near, near_from=max(0, win.burn - back), slack=JITTER_FLIP_SLACK_RAD)
    block = max(8, int(round(DIFFUSION_BLOCK_S / period)))
    j, se_j = position_jitter(d, win.mask & ~near[:, None], frame, block)
    return j, se_j, _axis_jitter(theta, drives, win, opt, traj[:, 0, 2], frame)


def position_jitter(d: np.ndarray, ok: np.ndarray, frame: np.ndarray,
                    block_frames: int = 40) -> tuple[float, float]:
    """The detection jitter (um per axis) and its standard error from position errors ``d`` (W, G, 2): from
    each window's start detection (at frame ``frame``, increasing) to the one g = 1..G frames later, detected
    where ``ok`` (W, G); 0 and inf with too few.

    White jitter n gives the error of an interval [a, b] n_b - n_a, so two intervals that meet ([a, b], [b, c])
    covary by -jitter^2; the diffusion adds only to an interval with itself. A share of the errors that drifts
    over seconds (a mobility or a speed off the model's) adds to every pair alike, so per pair of interval
    lengths the meeting pairs are read against the mean of pairs that start 1 to 4 frames after the first one
    ends (SLOW_LAGS; taken alone, the meeting pairs of consecutive frames read 0.41 um for 0.69 on plant 6273,
    mobility std 0.17). The lengths' readings are pooled by their inverse variance. Where the detector drops
    frames, few runs of consecutive frames are whole, and the longer intervals hold most of the meeting pairs
    (60 % of the frames dropped: 0.064 pairs of consecutive frames per frame, 0.58 of intervals up to 3 frames).
    The error is a bootstrap over blocks of ``block_frames`` of window starts (pairs that share a detection
    covary), or with fewer than 5 blocks the pooled inverse variance."""
    gaps = d.shape[1]
    ok, z, c0 = ok.copy(), np.zeros_like(d), np.full(gaps, math.inf)
    for g in range(gaps):  # each length without wall contacts and glitches, about its mean
        if ok[:, g].any():
            ok[:, g] &= _inliers(d[:, g], d[ok[:, g], g])
            z[ok[:, g], g] = d[ok[:, g], g] - d[ok[:, g], g].mean(axis=0)
            c0[g] = float(np.mean(z[ok[:, g], g] ** 2))
    block = frame // block_frames
    n_blocks = int(block.max()) + 1 if len(block) else 0
    sums, counts, weights = [], [], []  # per pair of lengths: per block, the meeting and the slow pairs' sums
    for g1 in range(1, gaps + 1):
        for g2 in range(1, gaps + 1):
            s_c, n_c = [], []
            for lag in (g1, *(g1 - 1 + slow for slow in SLOW_LAGS)):
                later = np.searchsorted(frame, frame + lag).clip(max=len(frame) - 1)
                pair = ok[:, g1 - 1] & ok[later, g2 - 1] & (frame[later] == frame + lag)
                product = np.sum(z[:, g1 - 1] * z[later, g2 - 1], axis=-1)
                s_c.append(np.bincount(block[pair], product[pair], n_blocks))
                n_c.append(2.0 * np.bincount(block[pair], minlength=n_blocks))
            pairs = np.array([n.sum() for n in n_c]) / 2.0
            if pairs.min() < 10:
                continue
            sums.append(np.array(s_c))
            counts.append(np.array(n_c))
            weights.append(1.0 / (c0[g1 - 1] * c0[g2 - 1]
                                  * (1.0 / pairs[0] + float(np.mean(1.0 / pairs[1:])) / len(SLOW_LAGS)) / 2.0))
    if not weights:
        return 0.0, math.inf
    w = np.array(weights) / np.sum(weights)
    sums_b, counts_b = np.array(sums), np.array(counts)  # (C, 1 + slow lags, blocks)

    def square(times: np.ndarray) -> float:
        """The pooled jitter^2 with each block taken ``times`` times."""
        mean = (sums_b @ times) / np.maximum(counts_b @ times, 1.0)
        return float(w @ (mean[:, 1:].mean(axis=1) - mean[:, 0]))

    j2 = square(np.ones(n_blocks))
    # the blocks resampled as the growth's are (each block a row of its own)
    draws = _block_draws(np.arange(n_blocks), lambda drawn: square(np.bincount(drawn, minlength=n_blocks)
                                                                       .astype(float)))
    se_j2 = 1.0 / math.sqrt(float(np.sum(weights))) if draws is None else float(np.std(draws, ddof=1))
    j = math.sqrt(max(0.0, j2))
    return j, se_j2 / (2.0 * max(j, math.sqrt(se_j2)))


def _lag1_covariance(d: np.ndarray, ok: np.ndarray, frame: np.ndarray) -> float | None:
    """The lag-1 autocovariance of one-step errors ``d`` (W, D; detected where ``ok``, starting at frames
    ``frame``, increasing) over the pairs on consecutive frames, without wall contacts and glitches
    (:func:`_inliers`; None: fewer than 10 pairs)."""
    if not ok.any():
        return None
    ok = ok & _inliers(d, d[ok])
    z = d - d[ok].mean(axis=0)
    later = np.searchsorted(frame, frame + 1).clip(max=len(frame) - 1)
    pair = ok & ok[later] & (frame[later] == frame + 1)
    return float(np.mean(z[pair] * z[later[pair]])) if pair.sum() >= 10 else None


def _axis_jitter(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
                 axis: np.ndarray, frame: np.ndarray) -> float:
    """The detected axis's jitter (rad) from the windows' first-step axis errors: white axis jitter a gives
    errors a_{k+1} - c a_k, c the model's answer to its start axis, whose lag-1 covariance is -c a^2."""
    if win.axis is None:
        return math.nan
    turned = trajectory(theta, drives, replace(win, h0=win.h0 + 0.01), opt)[:, 0, 2]
    answer = float(np.median(_axis_difference(turned - axis) / 0.01))
    d = _axis_difference(win.axis[:, 0] - axis)
    covariance = _lag1_covariance(np.nan_to_num(d)[:, None], ~np.isnan(d), frame) if answer > 0 else None
    if covariance is None:
        return math.nan
    return math.sqrt(max(0.0, -covariance / answer))


class _Prediction(NamedTuple):
    """The windows' predictions at one theta: what the diffusion's and the mobility's estimates start from."""

    traj: np.ndarray  # (W, H, 2) positions
    axis: np.ndarray  # (W, H)
    still: np.ndarray  # (W, H, 2) the positions the drift alone makes (v_max ~ 0)
    #: (KNOWN_NOISE_COPIES, W, H, 2) draws of what the base's heading noise adds to the positions
    #: (:func:`_heading_shares`); None without one, or for a seen ribbon, whose share :func:`_window_noise` draws
    heading: np.ndarray | None
    #: (W, H + 1) a seen ribbon's predicted curvature at the windows' start and steps (None: not a seen ribbon)
    curvature: np.ndarray | None = None

    def heading_draw(self, i: int) -> np.ndarray | None:
        """The ``i``-th draw of the heading noise's share (None: :func:`_window_noise` draws it)."""
        return None if self.heading is None else self.heading[i]


def _predicted(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
               full: np.ndarray | None = None, curvature: np.ndarray | None = None) -> _Prediction:
    """The windows' predictions at ``theta`` (windows without doubtful flips; ``full``: their trajectory, where
    already made, and a seen ribbon's ``curvature`` with it)."""
    if opt.rendered and opt.base.bend_follow > 0 and curvature is None:
        curvature = np.zeros((len(win.t0), win.steps + 1))
        full = _trajectory(theta, drives, win, opt, curvature=curvature)
    elif full is None:
        full = trajectory(theta, drives, win, opt)
    zero = theta.copy()
    zero[2] = 1e-9
    sigma = opt.base.heading_noise_rad_sqrt_s
    heading = None
    if sigma > 0 and not (opt.rendered and opt.base.bend_follow > 0):
        heading = _heading_shares(theta, drives, win, opt, sigma, full)[..., :2]
    return _Prediction(full[..., :2], full[..., 2], simulate(zero, drives, win, opt), heading, curvature)


def _growth_fit(x: np.ndarray, y: np.ndarray, offset: np.ndarray, weight_offset: np.ndarray,
                free: int | None = None, iterations: int = 4) -> np.ndarray:
    """Non-negative coefficients of ``y ~ offset + x @ c`` for squared errors (column ``free`` may go negative):
    least squares reweighted by the fitted mean's inverse (a squared Gaussian error's std is proportional to its
    mean), so the many small early errors are not drowned by the few large late ones.

    The mean in the weights takes ``weight_offset``, the known share from draws independent of ``offset``'s:
    weights that follow the offset's own sampling noise weigh a row whose draws fell low (and so whose excess is
    large) more than one whose draws fell high, and read the difference as growth (the rendered paper rig at
    its true parameters: a diffusion of 3.85 um/sqrt(s) for 1.0; 2.6-2.9 with weights from independent draws)."""
    w = np.ones(len(y))
    coef = np.zeros(x.shape[1])
    lower = np.zeros(x.shape[1])
    if free is not None:
        lower[free] = -np.inf
    for _ in range(iterations):
        if free is None:
            coef, _ = nnls(x * w[:, None], (y - offset) * w)
        else:
            coef = lsq_linear(x * w[:, None], (y - offset) * w, bounds=(lower, np.inf), method="bvls").x
        # weighted by the mean the bounded coefficients give (with a negative one, the mean could reach 0)
        w = 1.0 / np.maximum(x @ np.maximum(coef, 0.0) + weight_offset, 1e-6)
    return coef


@dataclass(frozen=True)
class _Growth:
    """The diffusion's growth regression over the windows' used steps: regressors (jitter, diffusion, speed
    factor, start axis), squared errors, the base's known noise as an offset (and from independent draws for
    the weights, see :func:`_growth_fit`), each row's bootstrap block and window."""

    x: np.ndarray
    y: np.ndarray
    known: np.ndarray
    known_for_weights: np.ndarray
    block: np.ndarray
    window: np.ndarray
    #: How far off (a fraction) the known share may be: SEEN_SHARE_DOUBT for a seen ribbon and the heading
    #: noise's doubt (:func:`heading_share_doubt`) in quadrature.
    known_doubt: float = 0.0

    def scaled(self, factor: float) -> _Growth:
        """The regression with the known share scaled by ``factor``."""
        return replace(self, known=self.known * factor, known_for_weights=self.known_for_weights * factor)

    def offset(self, mobility_var: float | np.ndarray, for_weights: bool = False) -> np.ndarray:
        """The known offset with the mobility's share taken as known: ``mobility_var`` is the variance of the
        speed factor about the windows' scale, one value or one per window (its column is |pred|^2)."""
        var = mobility_var[self.window] if np.ndim(mobility_var) else mobility_var
        return (self.known_for_weights if for_weights else self.known) + var * self.x[:, 2]

    def fit(self, mobility_var: float | np.ndarray, rows: np.ndarray | slice = slice(None),
            free: int | None = None) -> np.ndarray:
        """:func:`_growth_fit`'s coefficients over ``rows``, the mobility's share taken as known."""
        return _growth_fit(self.x[rows], self.y[rows], self.offset(mobility_var)[rows],
                           self.offset(mobility_var, for_weights=True)[rows], free)


def _growth(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions, period: float,
            predicted: _Prediction, heading_doubt: float = 0.0) -> _Growth | None:
    """How the windows' errors grow with the step k = 1..H, as a regression (None: too few errors).

    Per window and step, the squared position error (both axes) has the mean 4 j^2 (the detection jitter at
    the start and at the step) + 2 q^2 k T (the diffusion since the start) + the base's known noise (heading
    noise, slip, end exchange: simulated as in the mobility's null) + c_m |pred|^2 (a speed factor off 1: the
    mobility) + c_h |d pred / d h0|^2 (an error of the detected start axis). These are regressed with
    non-negative coefficients, the jitter free; the one-step split of 2 j^2 + q^2 T could not see q where the
    jitter dominates a step, and the growth without the heading noise took it for diffusion. ``predicted`` is
    :func:`_predicted`'s; ``heading_doubt`` how far off (a fraction) the known share may be for the heading
    noise's error (:func:`heading_share_doubt`), beside a seen ribbon's ``SEEN_SHARE_DOUBT``."""
    traj, axis, still, *_ = predicted
    pred = traj - still  # the displacement the speed makes (drift removed)
    turned = simulate(theta, drives, replace(win, h0=win.h0 + 0.01), opt)
    r = win.obs - traj
    use = _used_errors(r, win.mask)
    if use.sum() < 50:
        return None
    known = np.zeros((2, *use.shape))  # half the draws for the offset, half for the weights
    noise = _known_noise(opt, float(theta[0]))
    if noise.heading > 0 or noise.slip_um_s > 0 or noise.end_um > 0:
        rng = np.random.default_rng(DIFFUSION_SEED)
        capped = _capped(axis, win, float(theta[1]), period)
        for i in range(KNOWN_NOISE_COPIES):
            draw = _window_noise(rng, win, pred, axis, period, noise, capped, predicted.heading_draw(i),
                                 predicted.curvature)
            known[i % 2] += np.sum(draw ** 2, axis=-1) / (KNOWN_NOISE_COPIES // 2)
    k = np.broadcast_to(np.arange(1, win.steps + 1)[None, :], use.shape)
    cols = (np.full(use.shape, 4.0), 2.0 * k * period, np.sum(pred ** 2, axis=-1),
            np.sum(((turned - traj) / 0.01) ** 2, axis=-1))
    which = np.broadcast_to(np.arange(len(win.t0))[:, None], use.shape)[use]
    return _Growth(np.stack([c[use] for c in cols], axis=1), np.sum(r ** 2, axis=-1)[use], known[0][use],
                   known[1][use], _blocks(win, use), which,
                   math.hypot(SEEN_SHARE_DOUBT if opt.rendered else 0.0, heading_doubt))


def heading_share_doubt(heading: tuple[float, float] | None) -> float:
    """How far off (a fraction) the known share may be for the measured heading noise (value, standard error):
    the share grows as the noise's square, so twice the noise's relative error, its model-error floor counted
    (at most 1). The diffusion is read beside that share, and where the share dominates the errors' growth (a
    fast swarm with a noisy heading), a share off by this much moves the diffusion by more than its bootstrap
    sees: plant 6798's 0.64 um/sqrt(s), read at its true parameters, is 2.39, 1.62 and 0.16 with the heading
    noise at 0.9, 1 and 1.1 times its own 0.25 rad/sqrt(s)."""
    if heading is None or heading[0] <= 0:
        return 0.0
    floor = model_error_floor("heading_noise_rad_sqrt_s", {"heading_noise_rad_sqrt_s": heading[0]})
    return min(1.0, 2.0 * math.hypot(heading[1], floor) / heading[0])


def _used_errors(r: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(W, H) the detected errors ``r`` (W, H, D) used, robust to wall contacts and glitches: per step, those
    within 5 robust standard deviations (none at a step with fewer than 10)."""
    use = mask.copy()
    for k in range(r.shape[1]):
        rk = r[:, k][use[:, k]]
        if len(rk) < 10:
            use[:, k] = False
            continue
        use[:, k] &= _inliers(r[:, k], rk)
    return use


def _slip_and_end(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
                  period: float, predicted: _Prediction) -> dict[str, tuple[float, float]]:
    """The lateral slip's bound (um/s, where the base has a slip) and a seen ribbon's end exchange (um), each with
    its standard error, read from how the windows' errors grow along and across the predicted axis (their
    correlation times taken as the base's; empty: nothing to read, or too few errors).

    The growth regression of :func:`_growth`, each error split into its components along and across the axis:
    the jitter (2 j^2 each), the diffusion (q^2 k T each) and the model errors are in both, a speed factor off 1
    (the mobility) in the predicted displacement's, an error of the start axis across it. The slip moves the
    swarm across its axis and the end exchange its seen centre along it: each one's share (simulated at a
    reference amplitude, as the known noise is, and scaling as its square) gets a free coefficient, and the
    heading noise stays known. The isotropic diffusion, pinned along the axis where the slip is not and across
    it where the end exchange is not, is what tells them from it; the end exchange's share also saturates
    within its correlation time, where the diffusion's keeps growing (known where ``opt.seen_diffusion_um_sqrt_s``
    gives it: free, it takes the slip's share with what the model leaves out). Taken as the base's guess, a ribbon's
    exchange of 16 um for a guessed 8 read the slip 0 for 10 um/s (docs/twin.md, section 5). The error is a
    block bootstrap over the windows."""
    b = opt.base
    free = ([("slip_max_um_s", _Noise(slip_um_s=b.slip_max_um_s, slip_tau_s=b.slip_tau_s), b.slip_max_um_s)]
            if b.slip_max_um_s > 0 else [])
    if opt.rendered:
        reference = b.end_exchange_um if b.end_exchange_um > 0 else END_REFERENCE_UM
        free.append(("end_exchange_um", _Noise(end_um=reference, end_tau_s=b.end_tau_s, length_um=b.length_um),
                     reference))
    traj, axis, still, *_ = predicted
    pred = traj - still
    r = win.obs - traj
    use = _used_errors(r, win.mask)
    if not free or use.sum() < 50:
        return {}
    along = np.stack([np.cos(axis), np.sin(axis)], axis=-1)
    across = np.stack([-np.sin(axis), np.cos(axis)], axis=-1)

    def split(v: np.ndarray) -> np.ndarray:
        """(W, H, 2) the components of ``v`` along and across the predicted axis."""
        return np.stack([np.sum(v * along, axis=-1), np.sum(v * across, axis=-1)], axis=-1)

    fixed = replace(_known_noise(opt, float(theta[0])), slip_um_s=0.0, end_um=0.0)
    rng = np.random.default_rng(DIFFUSION_SEED)
    capped = _capped(axis, win, float(theta[1]), period)
    known, shares = np.zeros((2, *use.shape, 2)), np.zeros((len(free), *use.shape, 2))
    for i in range(KNOWN_NOISE_COPIES):
        if fixed.heading > 0:
            share = predicted.heading_draw(i)
            known[i % 2] += split(_window_noise(rng, win, pred, axis, period, fixed, capped, share)) ** 2 / (
                KNOWN_NOISE_COPIES // 2)
        for j, (_, noise, amplitude) in enumerate(free):
            draw = _window_noise(rng, win, pred, axis, period, noise, curvature=predicted.curvature)
            shares[j] += split(draw) ** 2 / (KNOWN_NOISE_COPIES * amplitude ** 2)
    turned = simulate(theta, drives, replace(win, h0=win.h0 + 0.01), opt)
    k = np.broadcast_to(np.arange(1, win.steps + 1)[None, :, None], (*use.shape, 2))
    growth = k * period
    if opt.seen_diffusion_um_sqrt_s is not None:
        known += opt.seen_diffusion_um_sqrt_s ** 2 * growth
    cols = (np.full(k.shape, 2.0), *([growth] if opt.seen_diffusion_um_sqrt_s is None else []), split(pred) ** 2,
            split((turned - traj) / 0.01) ** 2, *shares)
    rows = np.broadcast_to(use[..., None], k.shape)
    x = np.stack([c[rows] for c in cols], axis=1)
    y, offset, weight_offset = split(r)[rows] ** 2, known[0][rows], known[1][rows]
    columns = len(cols) - len(free) + np.arange(len(free))
    # the end exchange's error from its square left unbounded in the replicates (bounded, a read of 0 had none)
    end = int(columns[-1]) if opt.rendered else None

    def squares(sel: np.ndarray | slice = slice(None), unbounded: int | None = None) -> np.ndarray:
        return _growth_fit(x[sel], y[sel], offset[sel], weight_offset[sel], unbounded)[columns]

    found = np.sqrt(squares())
    draws = _block_draws(_blocks(win, rows), lambda sel: squares(sel, end))
    out = {}
    for j, (name, _, _) in enumerate(free):
        if draws is None:
            error = math.inf
        elif columns[j] == end:
            error = root_error(float(found[j]), float(np.std(draws[:, j], ddof=1)))
        else:
            error = float(np.std(np.sqrt(np.maximum(draws[:, j], 0.0)), ddof=1))
        out[name] = (float(found[j]), error)
    return out


def _diffusion(growth: _Growth, mobility_var: float | np.ndarray) -> float:
    """The position diffusion (um/sqrt(s)) of the growth regression, the mobility's share (see
    :meth:`_Growth.offset`) taken as known."""
    return math.sqrt(float(growth.fit(mobility_var)[1]))


def _blocks(win: _Windows, use: np.ndarray) -> np.ndarray:
    """The bootstrap block (``DIFFUSION_BLOCK_S`` of window starts) of each used row of ``use`` ((W, H) or
    (W, H, C), rows in its order)."""
    window = np.broadcast_to(np.arange(len(win.t0)).reshape(-1, *([1] * (use.ndim - 1))), use.shape)[use]
    return np.floor((win.t0 - win.t0[0]) / DIFFUSION_BLOCK_S).astype(int)[window]


def _block_draws(block: np.ndarray, read: Callable[[np.ndarray], float | np.ndarray]) -> np.ndarray | None:
    """``read`` of DIFFUSION_BOOTSTRAP block-bootstrap resamples of the rows (overlapping windows share errors,
    so whole blocks of windows are drawn; a fixed seed), None with fewer than 5 blocks."""
    n_blocks = int(block.max()) + 1
    if n_blocks < 5:
        return None
    rows = [np.flatnonzero(block == b) for b in range(n_blocks)]
    rng = np.random.default_rng(DIFFUSION_SEED)
    return np.array([read(np.concatenate([rows[b] for b in rng.integers(n_blocks, size=n_blocks)]))
                     for _ in range(DIFFUSION_BOOTSTRAP)])


def _unbounded_squares(growth: _Growth, mobility_var: float | np.ndarray) -> np.ndarray | None:
    """A block bootstrap over the windows of the squared diffusion without its bound (None: fewer than 5
    blocks)."""
    return _block_draws(growth.block, lambda rows: float(growth.fit(mobility_var, rows, free=1)[1]))


def _diffusion_error(growth: _Growth, mobility_var: float | np.ndarray, diffusion: float) -> float:
    """The standard error of ``diffusion``, :func:`_diffusion`'s at ``mobility_var``: a block bootstrap over the
    windows (blocks of ``DIFFUSION_BLOCK_S``, as overlapping windows share errors), of the squared diffusion
    unbounded; the error is half its one-sigma interval mapped through the square root: se / 2q where q is well
    above the interval, sqrt(se) / 2 at 0 (not 0, as replicates bounded at 0 gave). Where the known share is a
    guess (``known_doubt``: a seen ribbon), half the diffusion's swing as the share moves by that fraction either
    way is added in quadrature: the diffusion is known no better than the share it is read beside."""
    draws = _unbounded_squares(growth, mobility_var)
    if draws is None:
        return math.inf
    noise = root_error(diffusion, float(np.std(draws, ddof=1)))
    if growth.known_doubt <= 0 or not np.any(growth.known > 0):
        return noise
    # a seen ribbon's known share is a guess: half the diffusion's swing over the share's doubt
    low, high = (_diffusion(growth.scaled(1.0 + d), mobility_var) for d in (-growth.known_doubt, growth.known_doubt))
    return math.hypot(noise, 0.5 * abs(low - high))


def root_error(root: float, se_square: float) -> float:
    """The standard error of a ``root`` read as the square root of a square with the error ``se_square``: half
    the square's one-sigma interval mapped through the square root (se / 2 root well above the interval,
    sqrt(se) / 2 at 0, where bounded replicates gave 0)."""
    q2 = root ** 2
    return 0.5 * (math.sqrt(q2 + se_square) - math.sqrt(max(q2 - se_square, 0.0)))


def _diffusion_and_mobility(growth: _Growth | None, theta: np.ndarray, win: _Windows, opt: FitOptions,
                            predicted: _Prediction,
                            jitter: float) -> tuple[float, float, float, float]:
    """The diffusion and the mobility std with their errors (the mobility's of its long run, see
    :func:`_mobility`), each taking the other's share as known.

    The mobility's error grows with the displacement as the errors of a fit that is off do, so the growth
    regression's own speed-factor column took only part of it (two thirds of the realised mobility variance on
    plant 5013) and the diffusion the rest. The per-window speed factors measure the mobility directly, but
    their null is built on the diffusion: so from no mobility, the diffusion given the mobility and the
    mobility given the diffusion alternate until the mobility settles (to 0.001, a few rounds). That loop feeds
    back (a diffusion read low shrinks the null, which reads the mobility high, which lowers the diffusion), so
    it runs only where the factors measure a mobility of at least ``MOBILITY_KNOWN_Z`` standard errors; below,
    the regression's own column takes it, as before (on development plants 1002 and 1009, 4.7 um of jitter and
    little mobility, the loop drove the diffusion from 1.5 and 0.8 to 0, true 1.9 and 1.0)."""
    if growth is None:
        mob, _, se_long_run = _mobility(theta, win, opt, predicted, 0.0, jitter)
        return 0.0, math.inf, mob, se_long_run
    mob = 0.0
    for i in range(NOISE_ROUNDS):
        diff = _diffusion(growth, mob ** 2)
        new, se_mob, se_long_run = _mobility(theta, win, opt, predicted, diff, jitter)
        if i == 0 and new < MOBILITY_KNOWN_Z * se_mob:
            return diff, _diffusion_error(growth, 0.0, diff), new, se_long_run
        settled = abs(new - mob) < 1e-3
        mob = new
        if settled:
            break
    diff = _diffusion(growth, mob ** 2)
    return diff, _diffusion_error(growth, mob ** 2, diff), mob, se_long_run


def _inliers(values: np.ndarray, sample: np.ndarray, floor: float = 1e-9) -> np.ndarray:
    """Rows of ``values`` (N, D) within 5 robust standard deviations (1.4826 median absolute deviations, per
    column, at least ``floor``) of ``sample``'s median on every column: wall contacts and glitches out, a
    Gaussian's tails kept (a trimmed quantile would bias its variance low)."""
    med = np.median(sample, axis=0)
    scale = _mad_std(sample, axis=0) + floor
    return np.all(np.abs(values - med) <= 5.0 * scale, axis=1)


def _moved_squares(predicted: _Prediction, win: _Windows) -> np.ndarray:
    """(W,) each window's squared predicted displacement by the speed (drift removed), summed over its
    detected steps: how much a window tells of its speed factor."""
    pred = predicted.traj - predicted.still
    return np.sum(pred * pred * win.mask[..., None], axis=(1, 2))


def _speed_factors(pred: np.ndarray, disp: np.ndarray, mask: np.ndarray, use: np.ndarray) -> np.ndarray:
    """Each used window's speed factor: the least-squares scale of its predicted displacements ``pred`` onto the
    observed ones ``disp`` (both (W, H, 2), drift removed)."""
    m = mask[..., None]
    return np.sum(pred * disp * m, axis=(1, 2))[use] / np.sum(pred * pred * m, axis=(1, 2))[use]


def _robust_spread(f: np.ndarray) -> float:
    """The factors' variance without those beyond 5 robust standard deviations (windows with a wall contact or
    a glitch); not a quantile-based spread, which takes a lumpy spread of a few slow mobility values for less
    than it is."""
    return float(np.var(f[_inliers(f[:, None], f[:, None], floor=1e-12)]))


@dataclass(frozen=True)
class _Noise:
    """What a window's observations hold beside the model's prediction: the diffusion (um/sqrt(s)) and
    detection jitter (um) the fit estimates, and what the base knows: the heading noise (rad/sqrt(s), relaxing
    with the heading lag), the lateral slip (um/s bound, correlation time), and for detections of a rendered
    ribbon the seen centre's end exchange (um along the axis, correlation time) and the bend of the heading's
    corrections (the shape's bend_follow, bend_tau_s, length, the stiction band and the camera's view of the bend,
    FitOptions.seen_bend_gain; 0: no bend)."""

    diffusion: float = 0.0
    jitter: float = 0.0
    heading: float = 0.0
    tau_heading_s: float = 1.0
    slip_um_s: float = 0.0
    slip_tau_s: float = 1.0
    end_um: float = 0.0
    end_tau_s: float = 1.0
    bend_follow: float = 0.0
    bend_tau_s: float = 1.0
    length_um: float = 0.0
    turn_band_rad: float = 0.0
    bend_gain: float = 1.0


def _known_noise(opt: FitOptions, tau_heading_s: float, diffusion: float = 0.0, jitter: float = 0.0) -> _Noise:
    """The base's known noise, beside a diffusion and jitter."""
    b = opt.base
    seen = opt.rendered
    return _Noise(diffusion, jitter, b.heading_noise_rad_sqrt_s, tau_heading_s, b.slip_max_um_s, b.slip_tau_s,
                  b.end_exchange_um if seen else 0.0, b.end_tau_s, b.bend_follow if seen else 0.0, b.bend_tau_s,
                  b.length_um, b.turn_deadband_rad, opt.seen_bend_gain)


def _ou_path(rng: np.random.Generator, n: int, tau_s: float, period: float) -> np.ndarray:
    """A unit-variance Ornstein-Uhlenbeck process sampled every ``period`` (n values), from its stationary law."""
    a = math.exp(-period / tau_s)
    z = np.empty(n)
    z[0] = rng.standard_normal()
    kick = math.sqrt(1.0 - a * a) * rng.standard_normal(n)
    for i in range(1, n):
        z[i] = a * z[i - 1] + kick[i]
    return z


def _capped(axis: np.ndarray, win: _Windows, max_turn_rate: float, period: float) -> np.ndarray:
    """(W, H): where the predicted axis turned at the turn cap over the whole step (mod pi, so a flip is no
    turn)."""
    turned = np.diff(np.concatenate([win.h0[:, None], axis], axis=1), axis=1)
    return np.abs(_axis_difference(turned)) >= 0.9 * max_turn_rate * period


def _window_noise(rng: np.random.Generator, win: _Windows, pred: np.ndarray, axis: np.ndarray, period: float,
                  noise: _Noise, capped: np.ndarray | None = None, heading: np.ndarray | None = None,
                  curvature: np.ndarray | None = None) -> np.ndarray:
    """One synthetic draw (W, H, 2) of what the windows' observations hold beside the model's prediction, drawn
    once along the recording's detection grid so that overlapping windows share it, as they do in a recording:
    the diffusion as a random walk since the window's start, the detection jitter at each step minus that of
    the start (each window starts from a detected position), the heading noise (an Ornstein-Uhlenbeck
    deviation relaxing with the heading lag, turning the window's predicted steps ``pred``; in the steps where
    the turn cap binds, ``capped``, the turn does not answer the deviation, which then accumulates), the
    lateral slip (across the predicted ``axis``, integrated since the start) and the end exchange (along the
    axis, minus the start's). With ``heading`` (W, H, 2), one of :func:`_heading_shares`' draws, that is the
    heading noise's share instead (the linear deviation above stays for a seen ribbon, whose corrections bend
    it). With ``curvature`` (W, H + 1), the predicted bend at the start and each step, the end exchange moves
    the seen centre along the bent arc (:func:`seen_shift_gain`)."""
    s = np.rint((win.t0 - win.t0[0]) / period).astype(int)
    n = int(s[-1]) + win.steps + 1
    walk = np.cumsum(noise.diffusion * math.sqrt(period) * rng.standard_normal((n, 2)), axis=0)
    jit = noise.jitter * rng.standard_normal((n, 2))
    steps = np.arange(1, win.steps + 1)[None, :]
    idx = s[:, None] + steps
    out = walk[idx] - walk[s][:, None] + jit[idx] - jit[s][:, None]
    if heading is not None:
        out = out + heading
    elif noise.heading > 0:
        kick = noise.heading * math.sqrt(period) * rng.standard_normal(n)
        dev = _heading_deviation(kick, s, idx, axis, period, noise, capped)
        step = np.diff(pred, axis=1, prepend=np.zeros((len(s), 1, 2)))
        turned = np.stack([-step[..., 1], step[..., 0]], axis=-1) * dev[..., None]
        out = out + np.cumsum(turned, axis=1)
        if noise.bend_follow > 0:
            out = out + _correction_bend(kick, s, idx, step, axis, win.h0, period, noise, capped)
    across = np.stack([-np.sin(axis), np.cos(axis)], axis=-1)
    if noise.slip_um_s > 0:
        slip = noise.slip_um_s * np.tanh(_ou_path(rng, n, noise.slip_tau_s, period))
        out = out + np.cumsum(slip[idx - 1][..., None] * across * period, axis=1)
    if noise.end_um > 0:
        e = noise.end_um * _ou_path(rng, n, noise.end_tau_s, period)
        # along the ribbon's body: the model's axis, read the other way after each flip of its rolling sense (a
        # flip does not move the ribbon's ends); the start's along the model's own axis too: the detected heading
        # may read the ribbon the other way round, and then the start's offset doubled the share instead of
        # cancelling it
        _, flip = _predicted_turns(axis)
        body = np.stack([np.cos(axis), np.sin(axis)], axis=-1) * np.where(np.cumsum(flip, axis=1) % 2, -1.0, 1.0)[..., None]
        now, start = e[idx], e[s]
        if curvature is not None:
            gain = seen_shift_gain(curvature, noise.length_um)
            now, start = now * gain[:, 1:], start * gain[:, 0]
        out = out + now[..., None] * body - (start[:, None] * body[:, 0])[:, None, :]
    return out


def seen_shift_gain(curvature: np.ndarray, length_um: float) -> np.ndarray:
    """How far a bent ribbon's seen centre moves along its axis per um its ends' exchange shifts it along its
    arc: sin(kappa L / 2) / (kappa L / 2), the mean of an arc of length L shifted along itself (the move across
    is second order). At the shape's limit, kappa L = 1.5, it is 0.91."""
    return np.sinc(np.asarray(curvature) * length_um / (2.0 * np.pi))


def _predicted_turns(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(W, H) the predicted axis's turn in each step (rad; the first step's as the second's) and where it
    flipped: a turn of about pi is the head-tail flip, no turn, and is taken less pi."""
    turned = _wrap(np.diff(axis, axis=1, prepend=2.0 * axis[:, :1] - axis[:, 1:2]))
    flip = np.abs(turned) > 0.5 * np.pi
    turned = np.where(flip, _wrap(turned - np.pi), turned)
    flip[:, 0] = False  # the first step's turn is extrapolated, not a flip the model made
    return turned, flip


def _heading_deviation(kick: np.ndarray, s: np.ndarray, idx: np.ndarray, axis: np.ndarray, period: float,
                       noise: _Noise, capped: np.ndarray | None) -> np.ndarray:
    """(W, H) the heading's deviation from the model's that the heading noise's ``kick`` (drawn along the
    detection grid) makes since each window's start (the model starts from the detected axis): relaxing with
    the heading lag, except where the turn cap binds (``capped``: the turn does not answer the deviation, which
    then accumulates) or, under a stiction band, inside the band (:func:`_banded_deviation`)."""
    if noise.turn_band_rad > 0:
        return _banded_deviation(kick, s, idx, axis, period, noise, capped)
    relax = math.exp(-period / noise.tau_heading_s)
    a = np.full(idx.shape, relax)
    # a relaxing step's kick is the exact Ornstein-Uhlenbeck one: the noise of the step relaxes within it too
    gain = np.full(idx.shape, math.sqrt(noise.tau_heading_s * (1.0 - relax ** 2) / (2.0 * period)))
    if capped is not None:
        a[capped], gain[capped] = 1.0, 1.0
    dev = np.empty(idx.shape)
    dev[:, 0] = gain[:, 0] * kick[idx[:, 0]]
    for k in range(1, idx.shape[1]):
        dev[:, k] = a[:, k] * dev[:, k - 1] + gain[:, k] * kick[idx[:, k]]
    return dev


def _banded_deviation(kick: np.ndarray, s: np.ndarray, idx: np.ndarray, axis: np.ndarray, period: float,
                      noise: _Noise, capped: np.ndarray | None) -> np.ndarray:
    """(W, H) the heading's deviation from the model's under a stiction band: a heading turns only by its
    error to the command beyond the band, so inside it the deviation the noise ``kick`` makes is not corrected.
    The model's error per step is read from its predicted turn (beyond the band by the turn over 1 - a); where
    it does not turn, it is inside the band, where the swarm's error was at the window's start (drawn along the
    recording with the same kicks and a steady command) as the model starts from the detected axis."""
    band, g = noise.turn_band_rad, 1.0 - math.exp(-period / noise.tau_heading_s)

    def corrected(off: np.ndarray) -> np.ndarray:
        """The turn an error to the command makes in a step."""
        return np.sign(off) * np.maximum(np.abs(off) - band, 0.0) * g

    off = np.empty(len(kick))
    o = 0.0
    for i, k in enumerate(kick.tolist()):
        o -= math.copysign(max(abs(o) - band, 0.0) * g, o) + k
        off[i] = o
    turned, _ = _predicted_turns(axis)
    model = np.clip(off[s], -band, band)
    dev = np.zeros(len(s))
    out = np.empty(idx.shape)
    for k in range(idx.shape[1]):
        turning = np.abs(turned[:, k]) > 1e-9
        model = np.where(turning, np.sign(turned[:, k]) * (band + np.abs(turned[:, k]) / g), model)
        step = corrected(model - dev) - corrected(model)
        if capped is not None:
            step = np.where(capped[:, k], 0.0, step)
        dev = dev + step + kick[idx[:, k]]
        model = np.where(turning, model - turned[:, k], model)
        out[:, k] = dev
    return out


def _correction_bend(kick: np.ndarray, s: np.ndarray, idx: np.ndarray, step: np.ndarray, axis: np.ndarray,
                     h0: np.ndarray, period: float, noise: _Noise, capped: np.ndarray | None) -> np.ndarray:
    """The seen centre's move (W, H, 2) by the bend of the heading's corrections: a ribbon turning back from a
    deviation of its heading (drawn from the heading noise's ``kick`` along the detection grid, relaxing with the
    heading lag) turns while it rolls, so it bends (the shape's bend_follow times the turn rate over the speed,
    low-passed, beyond the stiction band) and its seen centre moves across its axis, which the model, turning
    only by the command, does not do. Not where the turn is at the cap (``capped``: no correction) or the
    predicted turn already bends the ribbon to its limit; minus the bend at the window's start, which its
    detected start holds. On the paper rig (0.2 rad/sqrt(s), heading lag 0.6 s) the deviation's std is 0.11 rad
    and its correction moves the seen centre by several um."""
    a = math.exp(-period / noise.tau_heading_s)
    # the deviation as the exact discretisation of its Ornstein-Uhlenbeck law (kicks of variance
    # sigma^2 tau (1 - a^2) / 2, not sigma^2 T: 21 % more variance at T / tau = 0.2), from its stationary law
    kick = kick * math.sqrt(noise.tau_heading_s * (1.0 - a * a) / (2.0 * period))
    kick[0] /= math.sqrt(1.0 - a * a)
    dev = lfilter([1.0], [1.0, -a], kick)
    rate = -np.sign(dev) * np.maximum(np.abs(dev) - noise.turn_band_rad, 0.0) / noise.tau_heading_s
    b = 1.0 - math.exp(-period / noise.bend_tau_s)
    speed = np.maximum(np.hypot(step[..., 0], step[..., 1]) / period, 5.0)
    limit = 1.5 / noise.length_um
    # the predicted turns, in the model's rolling sense (a flip negates the curvature: the same ribbon, its
    # axis read the other way)
    turned, flip = _predicted_turns(axis)
    turned = turned / period
    # at the window's start: as on a straight path, less what the predicted turn's bend leaves to the limit
    nominal = noise.bend_follow * turned[:, 0] / speed[:, 0]
    straight = noise.bend_follow * lfilter([b], [1.0, b - 1.0], rate)[s] / speed[:, 0]
    kappa = np.clip(nominal + straight, -limit, limit) - np.clip(nominal, -limit, limit)
    kappa0 = kappa.copy()
    extra = np.where(capped, 0.0, rate[idx]) if capped is not None else rate[idx]
    bent = np.empty(axis.shape)
    for k in range(axis.shape[1]):
        kappa = np.where(flip[:, k], -kappa, kappa)
        nominal = noise.bend_follow * turned[:, k] / speed[:, k]
        target = (np.clip(nominal + noise.bend_follow * extra[:, k] / speed[:, k], -limit, limit)
                  - np.clip(nominal, -limit, limit))
        kappa = kappa + (target - kappa) * b
        bent[:, k] = kappa
    ox, oy = seen_offset(bent, axis, noise.length_um, noise.bend_gain)
    sx, sy = seen_offset(kappa0, axis[:, 0], noise.length_um, noise.bend_gain)
    return np.stack([ox - sx[:, None], oy - sy[:, None]], axis=-1)


def _heading_shares(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
                    sigma: float, clean: np.ndarray) -> np.ndarray:
    """(KNOWN_NOISE_COPIES, W, H, 3) draws of what a heading noise ``sigma`` (rad/sqrt(s)) adds to the windows'
    predicted positions and axis (mod pi) since each window's start: the model itself run with the simulator's
    kicks (scaled as its noise is above gamma_m), a fixed seed, minus ``clean``, its noise-free trajectory (W,
    H, 3) on the same windows. So the heading answers a deviation as it answers
    a command, with the lag, the stiction band and no faster than the turn cap: where the cap is small beside
    the noise, the cap, not the lag, bounds the deviation (plant 6326: the lag at its bound, 0.02 s, and a cap of
    0.35 rad/s; a deviation relaxing with the lag alone read the noise 3.5 times too high, and at the true
    parameters drew 25 % less of the position errors' growth than the recording shows, these draws 4 % more)."""
    b = opt.base
    g = np.abs(drives[1])
    factor = np.where(g > b.gamma_m_rad, 1.0 + (g - b.gamma_m_rad) / b.gamma_decay_rad, 1.0)
    plain = replace(win, doubtful=None)
    rng = np.random.default_rng(DIFFUSION_SEED)
    out = np.empty((KNOWN_NOISE_COPIES, *clean.shape))
    per_run = 8  # copies per run of the model, to bound its memory
    for first in range(0, KNOWN_NOISE_COPIES, per_run):
        kick = sigma * math.sqrt(opt.substep_s) * np.tile(factor, (per_run, 1)) * rng.standard_normal(
            (per_run * len(factor), factor.shape[1]))
        out[first:first + per_run] = _trajectory(np.tile(theta, (per_run, 1)), drives, plain, opt, kick=kick) - clean
    out[..., 2] = _axis_difference(out[..., 2])
    return out


def seen_axis_variance(kappa: np.ndarray, start: np.ndarray, steps_s: np.ndarray, end_exchange_um: float,
                       end_tau_s: float) -> np.ndarray:
    """(W, H) the variance the ribbon's shape adds to its seen axis's error to the predicted one at each step.

    The camera sees a ribbon's axis along the middle of its arc, which its ends' exchange shifts along the arc
    by end_exchange_um * z (z an Ornstein-Uhlenbeck process of unit variance and correlation time
    ``end_tau_s``): the seen axis is off the heading by kappa * that shift. Each window starts from the seen
    axis, so its start's error is carried by the model's answer ``start`` (W, H) to its start axis; ``kappa``
    (W, H + 1) is the predicted curvature at the start and the steps (``steps_s`` after it). Left out, this
    error, which grows over a window as the heading noise's deviation does, was read as heading noise (on the
    rendered paper rig 0.225 rad/sqrt(s) for 0.2, with it 0.218; docs/twin.md, section 5)."""
    k0, k = kappa[:, :1], kappa[:, 1:]
    rho = np.exp(-np.asarray(steps_s, float) / end_tau_s)
    return end_exchange_um ** 2 * (k ** 2 + (start * k0) ** 2 - 2.0 * start * k * k0 * rho)


def _heading_noise(theta: np.ndarray, drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions,
                   clean: np.ndarray, axis_jitter: float,
                   curvature: np.ndarray | None = None) -> tuple[float, float] | None:
    """The heading noise (rad/sqrt(s)) and its standard error, read from how the detected axis's errors to the
    windows' predicted axis grow with the step (``clean``: the windows' trajectory without doubtful flips, and
    for a seen ribbon ``curvature``, its curvature, :func:`seen_axis_variance`; None: no axis detected, or too
    few errors).

    Per window and step, the squared axis error (mod pi) has the mean a^2 (1 + s_k^2) (the axis's detection
    jitter ``axis_jitter`` at the step, and at the start carried by the model's answer s_k to its start axis)
    + sigma^2 d_k (the deviation a unit heading noise makes since the start, :func:`_heading_shares`;
    nonlinear in sigma where the cap or a stiction band bounds the answer, so d_k is drawn at the estimate and
    the estimate redone). The jitter is held at its lag-1 value (:func:`_jitter`): free, it took a share of the
    growth (plant 2002 at 0.2 rad/sqrt(s): 0.16). sigma^2 is regressed as the diffusion's growth is
    (:func:`_growth_fit`), without the windows whose flips the model decides near their threshold; its error is
    a block bootstrap over the windows of the square unbounded (:func:`root_error`: plant 6304's 0.02 read 0
    +- 0.002 from bounded replicates)."""
    if win.axis is None or not math.isfinite(axis_jitter):
        return None
    axis = clean[..., 2]
    d = _axis_difference(win.axis - axis)
    use = win.mask & ~np.isnan(d)
    if win.doubtful is not None:
        use[win.doubtful] = False
    d = np.nan_to_num(d)
    use = _used_errors(d[..., None], use)
    if use.sum() < 50:
        return None
    turned = trajectory(theta, drives, replace(win, h0=win.h0 + 0.01), opt)[..., 2]
    start = _axis_difference(turned - axis) / 0.01
    jitter = axis_jitter ** 2 * (1.0 + start[use] ** 2)
    if curvature is not None:
        steps_s = np.arange(1, win.steps + 1) * win.every * opt.substep_s
        # a start error answered by more than itself is a flip the probe's 0.01 rad tipped over its threshold
        answer = np.clip(start, -1.0, 1.0)
        b = opt.base
        jitter = jitter + seen_axis_variance(curvature, answer, steps_s, b.end_exchange_um, b.end_tau_s)[use]
    y = (d ** 2)[use]

    def square(x: np.ndarray, rows: np.ndarray | slice = slice(None), free: int | None = None) -> float:
        return float(_growth_fit(x[rows], y[rows], jitter[rows], jitter[rows], free)[0])

    sigma = max(opt.base.heading_noise_rad_sqrt_s, 0.05)
    for _ in range(HEADING_NOISE_ROUNDS):
        grown = np.mean(_heading_shares(theta, drives, win, opt, sigma, clean)[..., 2] ** 2, axis=0)
        x = (grown / sigma ** 2)[use][:, None]
        found = math.sqrt(square(x))
        sigma = max(found, 1e-3)
    draws = _block_draws(_blocks(win, use), lambda rows: square(x, rows, free=0))
    return found, math.inf if draws is None else root_error(found, float(np.std(draws, ddof=1)))


def _span_s(win: _Windows, opt: FitOptions) -> float:
    """How long the windows span, from the first one's start to the last one's end (s)."""
    return float(win.t0[-1] - win.t0[0]) + opt.horizon_s


def mobility_track(win: _Windows, period_s: float) -> MobilityTrack:
    """The windows' track: each one's start and its middle and last detection (where undetected, the nearest
    detection before it within the window, else the start)."""
    steps = win.steps
    xy = np.stack([win.x0, win.y0], axis=-1)[:, None, :].repeat(3, axis=1)
    for col, step in ((1, max(steps // 2, 1)), (2, steps)):
        for i in range(step):  # the latest detection at or before the step
            seen = win.mask[:, i]
            xy[seen, col] = win.obs[seen, i]
    t = win.t0[:, None] + np.array([0.0, max(steps // 2, 1), steps])[None, :] * period_s
    return MobilityTrack(t, xy)


def _mobility_values(win: _Windows, opt: FitOptions) -> float:
    """How many independent values of the mobility factor the fitted windows span (at least 1): one per two
    correlation times (``mobility_tau_s``)."""
    return max(_span_s(win, opt) / (2.0 * opt.base.mobility_tau_s), 1.0)


@dataclass(frozen=True)
class _Factors:
    """The used windows' speed factors (the mask ``use`` over all windows), and the variance a factor would
    have with no mobility variation (the windows' noise alone) with that variance's spread across null copies."""

    use: np.ndarray
    values: np.ndarray
    null_mean: float
    null_sd: float
    null_copies: int


def _factors(theta: np.ndarray, win: _Windows, opt: FitOptions, predicted: _Prediction,
             diffusion: float, jitter: float) -> _Factors | None:
    """Each window's speed factor and their null variance (None: fewer than 10 windows move far enough).

    The null spread (what the factors' spread would be with no mobility variation) is a parametric bootstrap:
    ``MOBILITY_NULL_COPIES`` synthetic copies of the windows' observations, the fitted model's own predictions
    plus the fitted diffusion, detection jitter and the known noise (heading noise, slip, end exchange), drawn
    with a fixed seed, their factors estimated the very same way. Inside a window the diffusion accumulates, so
    its residuals are correlated; an analytic variance that treats them as white takes the excess for mobility.
    ``predicted`` is :func:`_predicted`'s at the fitted latency."""
    base, axis, still, *_ = predicted
    pred = base - still
    use = _moved_squares(predicted, win) > (0.5 * theta[2] * opt.horizon_s) ** 2 * win.steps * 0.2
    if use.sum() < 10:
        return None
    values = _speed_factors(pred, win.obs - still, win.mask, use)
    rng = np.random.default_rng(MOBILITY_NULL_SEED)
    period = opt.substep_s * win.every
    noise = _known_noise(opt, float(theta[0]), diffusion, jitter)
    capped = _capped(axis, win, float(theta[1]), period)
    null = np.array([_robust_spread(_speed_factors(
        pred, pred + _window_noise(rng, win, pred, axis, period, noise, capped, predicted.heading_draw(i),
                                   predicted.curvature), win.mask,
        use)) for i in range(MOBILITY_NULL_COPIES)])
    return _Factors(use, values, float(null.mean()), float(null.std(ddof=1)), len(null))


def _mobility(theta: np.ndarray, win: _Windows, opt: FitOptions, predicted: _Prediction,
              diffusion: float, jitter: float) -> tuple[float, float, float]:
    """Relative std of the speed factor across windows beyond what the windows' noise explains (the
    :func:`_factors`' null), and two standard errors: they count the recording's about T / (2 mobility_tau_s)
    independent values of the factor and the null's spread across copies. The first takes the values' share
    as a large sample's, 1 / sqrt(2 n) of the std, the std standing for the recording's own spread (what the
    diffusion is read beside, and what the loop in :func:`_diffusion_and_mobility` weighs); the second is the
    error of the swarm's long-run std, which the twin takes (:func:`sample_std_error`)."""
    f = _factors(theta, win, opt, predicted, diffusion, jitter)
    if f is None:
        return 0.0, math.inf, math.inf
    std = math.sqrt(max(0.0, _robust_spread(f.values) - f.null_mean))
    n_eff = _mobility_values(win, opt)
    # the error: the mobility's few independent values (as a sample std), beside the noise's own share of the
    # observed spread (one copy's worth of the null's spread across copies) and the null mean's (over the copies)
    se_noise = f.null_sd * math.sqrt(1.0 + 1.0 / f.null_copies)
    scale, se_null = max(std, math.sqrt(f.null_mean)), se_noise / (2.0 * max(std, math.sqrt(se_noise)))
    return (std, math.hypot(scale / math.sqrt(2.0 * n_eff), se_null),
            math.hypot(scale * sample_std_error(n_eff), se_null))


def mean_variance_share(x: float) -> float:
    """The variance of a unit Ornstein-Uhlenbeck process's mean over ``x`` correlation times (1 at 0)."""
    return 1.0 if x <= 1e-9 else 2.0 / x * (1.0 - (1.0 - math.exp(-x)) / x)


def span_variance_share(span_s: float, window_s: float, tau_s: float) -> float:
    """The share of a drifting factor's long-run variance (an Ornstein-Uhlenbeck process of correlation time
    ``tau_s``; 0: constant) that its means over windows of ``window_s`` show about their mean over a recording
    of ``span_s``: the windows' own averaging and the recording's mean take the rest. The fit reads the
    mobility from the windows' spread about the recording's speed scale, so a 5-minute recording of a 20-s
    mobility showed 0.78 of its long-run variance (34 plants of 6000-6059; this gives 0.81) and a 150-s one
    0.70 (0.68); the twin draws the long run. At least 0.25, where a recording spans hardly more than a window."""
    if tau_s <= 0:
        return 1.0
    return max(0.25, mean_variance_share(window_s / tau_s) - mean_variance_share(span_s / tau_s))


def sample_std_error(n: float) -> float:
    """The standard error, relative to it, of a std read from ``n`` independent values: half the one-sigma
    interval of the std that could have given it (a chi-square's with n degrees of freedom). Over a few values
    the interval reaches far above the reading and little below it, and 1 / sqrt(2 n), a large sample's error,
    under-covered there: plant 6838's 0.145 read 0.062 +- 0.019 from about 5.6 of the mobility's values (the
    recording's own spread was 0.065), where half the interval is 0.36 of the reading against 0.30."""
    n = max(n, 1.0)
    return 0.5 * (math.sqrt(n / chi2.ppf(0.158655, n)) - math.sqrt(n / chi2.ppf(0.841345, n)))


def mobility_path(t_s: np.ndarray, factors: np.ndarray, at_s: np.ndarray, std: float, tau_s: float,
                  noise_var: float, noise_span_s: float,
                  regressors: np.ndarray | None = None, leave_out_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The mobility factor at times ``at_s`` and its variance about it: the posterior mean and variance of an
    Ornstein-Uhlenbeck process of mean 1, std ``std`` and correlation time ``tau_s``, given speed factors
    measured at ``t_s`` with an error of variance ``noise_var`` shared between measurements less than
    ``noise_span_s`` apart in proportion to their overlap (overlapping windows share their detections). A
    Gaussian-process smoother: it follows the factors as far as their noise lets it and returns to 1 where they
    say nothing; its variance is what is left of the mobility's share of a window's errors once the path is
    taken as known.

    With ``regressors`` (N, p), the factors' share along them (a speed curve off the truth reads as a factor
    that follows the pitch) is estimated jointly, by generalised least squares under the same covariance, and
    left out of the path: the path then takes only what the mobility's time structure tells apart (the
    variance leaves out that estimate's own error, which is small beside the path's).

    With ``leave_out_s``, each estimate leaves out the factors measured less than that from it, so that its
    error is independent of the noise a window there shares with them: a path that follows a window's own
    factor takes part of that window's noise along, and its variance then understates the window's error."""
    def prior(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return std ** 2 * np.exp(-np.abs(a[:, None] - b[None, :]) / tau_s)

    lag = np.abs(t_s[:, None] - t_s[None, :])
    cov = prior(t_s, t_s) + noise_var * np.maximum(0.0, 1.0 - lag / noise_span_s)
    y = factors - 1.0
    if regressors is not None:
        x = np.asarray(regressors, float).reshape(len(y), -1)
        cx = np.linalg.solve(cov, x)
        y = y - x @ np.linalg.solve(x.T @ cx, cx.T @ y)
    ahead = prior(at_s, t_s)
    if leave_out_s <= 0:
        gain = np.linalg.solve(cov, ahead.T).T  # (M, N): the posterior mean's weights on the factors
        return 1.0 + gain @ y, np.maximum(std ** 2 - np.sum(gain * ahead, axis=1), 0.0)
    prec = np.linalg.inv(cov)
    z = prec @ y
    w = prec @ ahead.T  # (N, M)
    mean = np.empty(len(at_s))
    var = np.empty(len(at_s))
    for m, a in enumerate(at_s):
        out = np.abs(t_s - a) < leave_out_s
        alpha, beta = z.copy(), w[:, m].copy()
        if out.any():
            # the solve without the factors left out, by the Schur complement of the precision P:
            # K_RR^-1 v_R = (P v)_R - P_RS P_SS^-1 (P v)_S
            ps = prec[:, out]
            corr = ps @ np.linalg.solve(prec[np.ix_(out, out)], np.stack([z[out], beta[out]], axis=1))
            alpha, beta = alpha - corr[:, 0], beta - corr[:, 1]
            alpha[out], beta[out] = 0.0, 0.0
        mean[m] = ahead[m] @ alpha
        var[m] = std ** 2 - ahead[m] @ beta
    return 1.0 + mean, np.maximum(var, 0.0)


def speed_curve_mobility_share(t_s: np.ndarray, regressors: np.ndarray, mobility_var: float,
                               tau_s: float, weights: np.ndarray | None = None) -> tuple[float, float]:
    """The variances of log v_max and of the speed exponent that a mobility drifting in time lends the speed
    curve: its factor over windows at ``t_s`` (an Ornstein-Uhlenbeck process of variance ``mobility_var`` and
    correlation time ``tau_s``) projected by least squares onto ``regressors`` (:func:`_pitch_regressors`), as a
    fit with one speed curve takes it. The constant's share is the recording's day (its mean mobility).

    ``weights`` are the windows' weights in that fit: one fitted on positions weighs a window's speed factor by
    its squared predicted displacement, so a steep speed curve reads its exponent from the few fast windows,
    and the mobility's drift among them moves it more than an even projection says (plant 6499: exponent
    1.76 for 1.48, where the even share was 0.076 and the weighted one 0.109)."""
    if len(t_s) < 2 or mobility_var <= 0:
        return 0.0, 0.0
    if not math.isfinite(mobility_var):  # the mobility unread: so is the long-run speed curve
        return math.inf, math.inf
    cov = mobility_var * np.exp(-np.abs(t_s[:, None] - t_s[None, :]) / tau_s)
    x = np.asarray(regressors, float)
    w = np.ones(len(x)) if weights is None else np.asarray(weights, float)
    proj = np.linalg.pinv(x * np.sqrt(w)[:, None]) * np.sqrt(w)[None, :]
    share = proj @ cov @ proj.T
    return float(share[0, 0]), float(share[1, 1])


_NORMAL_NODES, _NORMAL_WEIGHTS = np.polynomial.hermite_e.hermegauss(41)
#: E[tanh(z)^2] for a standard normal z: the mean square of the slip's unit law, tanh of its unit process.
SLIP_MEAN_SQUARE = float(_NORMAL_WEIGHTS @ np.tanh(_NORMAL_NODES) ** 2 / _NORMAL_WEIGHTS.sum())


def slip_bias_share(t_s: np.ndarray, speed_um_s: np.ndarray, slip_max_um_s: float, slip_tau_s: float) -> float:
    """The variance (rad^2) a lateral slip lends the motion bias: both move the swarm across its axis, the bias
    by its angle times the speed, so the slip's mean over the recording, weighted as the windows at ``t_s``
    with their predicted speeds weigh the bias, is read as bias. The slip (bound ``slip_max_um_s``, tanh of an
    Ornstein-Uhlenbeck process of correlation time ``slip_tau_s``) correlates windows a few seconds apart, and
    the sandwich saw a third of its share: on the rendered paper rig, five recordings read the bias at -0.11 to
    0.17 rad (std 0.11) for 0.06, with printed errors of 0.03; with this share 0.06 (docs/twin.md, section 5)."""
    v = np.asarray(speed_um_s, float)
    norm = float(v @ v)
    if slip_max_um_s <= 0 or len(v) < 2 or norm <= 0:
        return 0.0
    corr = np.exp(-np.abs(t_s[:, None] - t_s[None, :]) / slip_tau_s)
    return slip_max_um_s ** 2 * SLIP_MEAN_SQUARE * float(v @ corr @ v) / norm ** 2


def _pitch_regressors(drives: tuple[np.ndarray, ...], win: _Windows, opt: FitOptions) -> np.ndarray:
    """(W, 2): per window a constant and the mean log pitch ratio min(|gamma| / gamma_m, 1) of its driven
    substeps, the directions in which v_max and the speed exponent move a window's speed factor."""
    _, gamma, on, _ = drives
    g = np.log(np.clip(np.abs(gamma[:, win.burn:]) / opt.base.gamma_m_rad, 1e-3, 1.0))
    driven = on[:, win.burn:]
    mean = np.sum(g * driven, axis=1) / np.maximum(driven.sum(axis=1), 1)
    return np.stack([np.ones(len(mean)), mean], axis=1)


def _prediction(theta: np.ndarray, cmd: Commands, det: Detections, opt: FitOptions, latency: float,
                t_from: float, t_to: float) -> dict[str, float]:
    out: dict[str, float] = {}
    period = _period(det)
    for label, horizon in (("one_step", period), ("horizon", opt.horizon_s)):
        win = _windows(cmd, det, opt, t_from, t_to, horizon, max(opt.stride_s, period))
        if not len(win.t0):
            out[f"{label}_rms_um"] = math.nan
            out[f"{label}_baseline_rms_um"] = math.nan
            continue
        pred = simulate(theta, _drives(cmd, win, latency, opt.substep_s), win, opt)
        m = win.mask[:, -1]
        err = np.hypot(*(pred[:, -1] - win.obs[:, -1]).T)[m]
        out[f"{label}_rms_um"] = float(np.sqrt(np.mean(err ** 2)))
        # constant-velocity baseline: the last detected displacement per period, continued
        prev = _windows(cmd, det, opt, t_from - period, t_to, horizon + period, max(opt.stride_s, period))
        n = min(len(prev.t0), len(win.t0))
        if n:
            v = (prev.obs[:n, 0] - np.stack([prev.x0[:n], prev.y0[:n]], axis=1)) / period
            cv = np.stack([prev.obs[:n, 0, 0], prev.obs[:n, 0, 1]], axis=1) + v * horizon
            mm = prev.mask[:n, -1] & prev.mask[:n, 0]
            e = np.hypot(*(cv - prev.obs[:n, -1]).T)[mm]
            out[f"{label}_baseline_rms_um"] = float(np.sqrt(np.mean(e ** 2))) if len(e) else math.nan
    out["horizon_s"] = opt.horizon_s
    return out


#: The heading noise over the turn cap (sqrt(s)) from which the fit says that the turns' delay is not split
#: between the latency and the heading lag (NOISY_TURN_SHARE): fitted 0.75 and 0.85 on plants 6582 and 6662,
#: whose latency read 0.23 and 0.17 s long and heading lag 1.1 s for 0.47.
NOISY_TURN_RATIO = 0.7


def noisy_turn_notes(values: dict[str, float]) -> list[str]:
    """A note where the heading noise is strong for the turn cap (:data:`NOISY_TURN_RATIO`): there the latency
    and the lags trade against each other, and their errors are mostly the noisy turns' share."""
    if noisy_turn_ratio(values) < NOISY_TURN_RATIO:
        return []
    noise, cap = values["heading_noise_rad_sqrt_s"], values["max_turn_rate_rad_s"]
    return [f"the heading noise ({noise:.2f} rad/sqrt(s)) turns the swarm about as far in a second as the turn cap "
            f"({cap:.2f} rad/s) turns it back: the recording tells how long a turn takes from its command better "
            f"than how that delay splits between the latency ({values['command_latency_s']:.2f} s), the heading "
            f"lag ({values['tau_heading_s']:.2f} s) and the speed lag, so their errors hold a share for the noisy "
            f"turns (identify.NOISY_TURN_SHARE; docs/twin.md, section 5)"]


def bound_notes(values: dict[str, float]) -> list[str]:
    """Notes on the heading's lags that a recording cannot tell apart: a turn rate at the unlimited value
    (the heading lag alone explains the turns) or a heading lag at its bound (the turn cap alone does: plant
    6326 gave 0.02 s for 0.35 under a 0.39 rad/s cap; its heading noise, read with the cap bounding the
    corrections, stands: 0.32 rad/sqrt(s) for 0.30)."""
    notes = []
    if values["max_turn_rate_rad_s"] >= UNLIMITED_TURN_RATE:
        notes.append(f"the turn rate reached {values['max_turn_rate_rad_s']:.1f} rad/s: the heading lag alone "
                     f"explains the turns, so the twin's turn rate is unlimited (0)")
    if values["tau_heading_s"] <= 1.5 * LOWER[0]:
        notes.append(f"the heading lag reached its bound ({values['tau_heading_s']:.2f} s): the turn cap alone "
                     f"explains the turns, so the lag is not measured, and the twin answers a small heading "
                     f"deviation at the cap, faster than a swarm with a longer lag would (docs/twin.md, section 5)")
    return notes


def fit(cmd: Commands, det: Detections, opt: FitOptions = FitOptions()) -> FitResult:
    """Identify the plant; raises :class:`SwarmbusError` when the recording cannot (see :func:`check_inputs`).

    The fit's algebra is on small matrices, where BLAS threads only add CPU time (a 5-minute fit on two idle
    cores: 50 s of CPU in 33 s with them, 34 s in 34 s on one), taken from whatever else runs; so it runs on
    one thread, which also makes its rounding the same on machines with any number of cores."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _fit(cmd, det, opt)


def in_time_order(cmd: Commands, det: Detections) -> tuple[Commands, Detections]:
    """The commands and detections sorted by their stamps, every detection without a position marked lost (marked
    so or not)."""
    order = np.argsort(cmd.t_s, kind="stable")
    cmd = Commands(*(np.asarray(a)[order] for a in (cmd.t_s, cmd.alpha_rad, cmd.gamma_rad, cmd.enabled)))
    order = np.argsort(det.t_s, kind="stable")
    det = Detections(*(np.asarray(a)[order] for a in (det.t_s, det.x_um, det.y_um, det.heading_rad, det.lost)))
    return cmd, replace(det, lost=det.lost.astype(bool) | ~np.isfinite(det.x_um) | ~np.isfinite(det.y_um))


def _fit(cmd: Commands, det: Detections, opt: FitOptions) -> FitResult:
    cmd, det = in_time_order(cmd, det)
    check_inputs(cmd, det, opt)
    seen = np.flatnonzero(~det.lost)
    flagged, off_um = glitches(det.t_s[seen], det.x_um[seen], det.y_um[seen])
    faults = detector_faults(det.t_s, flagged, off_um)
    glitch = seen[flagged]
    det = replace(det, lost=det.lost | np.isin(np.arange(len(det.t_s)), glitch))
    opt = replace(opt, substep_s=grid_substep(_period(det), opt.substep_s))
    t_start, t_end = float(det.t_s[0]), float(min(det.t_s[-1], cmd.t_s[-1] + 1.0))
    t_split = t_start + (1.0 - opt.holdout) * (t_end - t_start)
    win = _windows(cmd, det, opt, t_start, t_split, opt.horizon_s, opt.stride_s)
    if len(win.t0) < 20:
        raise SwarmbusError(f"the recording has only {len(win.t0)} stretches of {opt.horizon_s:g} s with the swarm "
                            f"detected throughout; at least 20 are needed; {RECORD_INSTEAD}.")
    if opt.held is not None:  # a known plant: only its noise is read
        theta, latency = np.array(opt.held[0], float), opt.held[1] + 0.5 * opt.substep_s
        win = _with_doubtful(theta, _drives(cmd, win, latency, opt.substep_s), win, opt)
        n = _read_noise(theta, latency, None, cmd, det, win, opt, t_start, t_split)
        values, stderr = n.read()
        return FitResult(values, with_floors(values, stderr), {}, len(win.t0), [], faults,
                         mobility_track(win, _period(det)))
    # short windows first: robust to a poor start, they fix the latency coarsely
    latency = 0.15
    drives = _drives(cmd, win, latency, opt.substep_s)
    theta = min((_solve(start, drives, win, opt, 40) for start in _initial(opt)), key=lambda r: r[1])[0]
    if opt.axis_weight_um_per_rad is None:
        opt = replace(opt, axis_weight_um_per_rad=_axis_weight(theta, drives, win, opt))
    latency = _coarse_latency(theta, cmd, win, opt)
    theta, _, _ = _solve(theta, _drives(cmd, win, latency, opt.substep_s), win, opt, 60)
    win = _with_doubtful(theta, _drives(cmd, win, latency, opt.substep_s), win, opt)
    # the latency trades against the lags: profile it jointly, the other parameters refitted at each point,
    # on a fine grid around the coarse value, extended while the best point is at its edge
    tried: dict[int, tuple[np.ndarray, float]] = {}

    def refit(k: int) -> None:
        if k not in tried:
            near = min(tried, key=lambda j: abs(j - k)) if tried else None
            start = theta if near is None else tried[near][0]
            th, cost, _ = _solve(start, _drives(cmd, win, k * opt.substep_s, opt.substep_s), win, opt, 12)
            tried[k] = (th, cost)

    k0, k_max = int(round(latency / opt.substep_s)), int(round(opt.latency_max_s / opt.substep_s))
    for k in range(max(0, k0 - 4), min(k_max, k0 + 4) + 1):
        refit(k)
    while True:
        best_k = min(tried, key=lambda j: tried[j][1])
        edge = best_k - 1 if best_k == min(tried) and best_k > 0 else (
            best_k + 1 if best_k == max(tried) and best_k < k_max else None)
        if edge is None:
            break
        refit(edge)
    # then the latency between grid points jointly with the rest: the split substeps make the prediction
    # continuous in it, and the trust region slides along the valley where it trades against the lags (a
    # profile's separate refits stop short of their minima and so jump between neighbouring points)
    theta, latency, jac = _solve_with_latency(tried[best_k][0], best_k * opt.substep_s, cmd, win, opt, 100)
    n = _read_noise(theta, latency, jac, cmd, det, win, opt, t_start, t_split)
    theta, latency, jac, drives, fitted, predicted, opt = n.theta, n.latency, n.jac, n.drives, n.fitted, n.predicted, n.opt
    period, mid = _period(det), win.t0 + 0.5 * opt.horizon_s
    resid = _residuals(theta, drives, fitted, opt)
    # the robust loss's weights, as least_squares applied them, for the sandwich
    z = (resid / opt.f_scale_um) ** 2
    wts = (1.0 + z) ** -0.25
    se = _sandwich(jac, resid * wts, fitted, opt.burn_in_s + opt.horizon_s)
    values = dict(zip(NAMES, (float(v) for v in theta), strict=True))
    stderr = dict(zip(NAMES, (float(v) for v in se[:-1]), strict=True))
    notes = ["each standard error holds the noise's share and, in quadrature, a floor for the fit's own model "
             "error (identify.MODEL_ERROR_FLOOR; docs/twin.md, section 5)"]
    # the model moves each substep with the heading and speed at its end, so it acts half a substep early: its
    # latency is the delay from stamp to action plus half its substep (the 0.01-s plant matched best 0.005 s
    # late by the 0.02-s model on plants 2001, 5012); reported is the delay itself (simulator_params maps it onto
    # the twin's substeps)
    values["command_latency_s"] = max(0.0, latency - 0.5 * opt.substep_s)
    ks = sorted(tried)
    grid = np.array(ks, float) * opt.substep_s
    # the profile's curvature, or where a few windows carry its preference the windows' bootstrap spread
    losses = np.array([_window_losses(trajectory(tried[k][0], _drives(cmd, win, k * opt.substep_s, opt.substep_s),
                                                 win, opt), win, opt) for k in ks])
    spread = latency_block_spread(grid, losses, _blocks(win, np.ones(len(win.t0), bool)))
    stderr["command_latency_s"] = max(
        _latency_stderr(grid, np.array([tried[k][1] for k in ks]), len(resid), win.steps), spread or 0.0)
    slopes = latency_trade(grid, np.array([tried[k][0] for k in ks]), ks.index(best_k))
    for name, slope in zip(NAMES, slopes, strict=True):
        stderr[name] = math.hypot(stderr[name], slope * stderr["command_latency_s"])
    noise, noise_errors = n.read()
    values.update(noise)
    stderr.update(noise_errors)
    notes += bound_notes(values) + noisy_turn_notes(values) + short_recording_notes(driven_s(cmd, det), opt)
    notes += glitch_notes(len(glitch), len(seen))
    unread = [name for name in NOISE if not math.isfinite(stderr[name])]
    notes += [NOISE_UNREAD.format(names=", ".join(unread))] if unread else []
    # the speed curve takes the mobility's drift over the recording along where it follows the pitches visited
    # (and v_max its mean, the recording's day), which no sandwich sees; the twin's speed curve is the long-run one
    # (the mobility's variance with its std's own error: a std read as 0 is not known to be 0)
    driven = drives[2][:, win.burn:].any(axis=1)
    var_log_v, var_exponent = speed_curve_mobility_share(
        mid[driven], _pitch_regressors(drives, win, opt)[driven], n.mob ** 2 + n.se_mob ** 2, opt.base.mobility_tau_s,
        _moved_squares(predicted, replace(win, doubtful=None))[driven])
    stderr["v_max_um_s"] = math.hypot(stderr["v_max_um_s"], values["v_max_um_s"] * math.sqrt(var_log_v))
    stderr["speed_exponent"] = math.hypot(stderr["speed_exponent"], math.sqrt(var_exponent))
    speed = np.hypot(*(predicted.traj - predicted.still)[:, -1].T) / opt.horizon_s
    stderr["motion_bias_rad"] = math.hypot(stderr["motion_bias_rad"], math.sqrt(slip_bias_share(
        mid[driven], speed[driven], opt.base.slip_max_um_s, opt.base.slip_tau_s)))
    prediction = _prediction(theta, cmd, det, opt, latency, t_split, t_end)
    return FitResult(values, with_floors(values, stderr), prediction, len(win.t0), notes, faults, mobility_track(win, period))


class _NoiseReads(NamedTuple):
    """What :func:`_read_noise` read, with the plant it ends at (the mobility's path refits it)."""

    theta: np.ndarray
    latency: float
    jac: np.ndarray | None
    drives: tuple[np.ndarray, ...]
    fitted: _Windows
    predicted: _Prediction
    diff: float
    se_diff: float
    mob: float
    se_mob: float
    jitter: float
    se_jitter: float
    measured: dict[str, tuple[float, float]]
    #: The options with the measured noise taken into the base.
    opt: FitOptions

    def read(self) -> tuple[dict[str, float], dict[str, float]]:
        """The noise's values and standard errors by name: the diffusion, the jitter, the mobility std and the base's
        noise measured."""
        values = {"noise_um_sqrt_s": self.diff, "detection_jitter_um": self.jitter, "mobility_std": self.mob}
        errors = {"noise_um_sqrt_s": self.se_diff, "detection_jitter_um": self.se_jitter, "mobility_std": self.se_mob}
        for name, (value, error) in self.measured.items():
            values[name], errors[name] = value, error
        return values, errors


def _read_noise(theta: np.ndarray, latency: float, jac: np.ndarray | None, cmd: Commands, det: Detections,
                win: _Windows, opt: FitOptions, t_start: float, t_split: float) -> _NoiseReads:
    """The noise beside the fitted plant ``theta`` at ``latency`` (the fit's, half a substep after the delay):
    the detection jitter, the base's noise the recording measures (heading noise, slip, end exchange), the
    diffusion and the mobility; where the mobility drifts, the plant is refitted along its path (unless
    ``opt.held``: a known plant stays as it is)."""
    drives = _drives(cmd, win, latency, opt.substep_s)
    jitter, se_jitter, axis_jitter = _jitter(theta, cmd, det, opt, latency, t_start, t_split)
    period = _period(det)
    plain = replace(win, doubtful=None)
    # the noise the base guesses where the recording measures it: the heading noise from the detected axis, the
    # slip's bound and a seen ribbon's end exchange from the errors across and along it; the known share, the
    # mobility's null and the twin draw these (the predictions do not depend on them, so the first noise()
    # below takes them too, with the heading noise's share drawn at its read value; a doubtful window's best
    # outcome differs from its threshold's, but the heading noise leaves doubtful windows out)

    # a seen ribbon's bent, shifted arc moves its seen axis, which the clean run's curvature gives
    kappa = np.zeros((len(win.t0), win.steps + 1)) if opt.rendered and opt.base.bend_follow > 0 else None
    clean = _trajectory(theta, drives, plain, opt, curvature=kappa)

    def read_heading(opt: FitOptions) -> tuple[FitOptions, tuple[float, float] | None, _Prediction]:
        """The heading noise read, taken into the base, and the windows' predictions."""
        b = opt.base
        heading = _heading_noise(theta, drives, win, opt, clean, axis_jitter,
                                 kappa if b.end_exchange_um > 0 else None)
        if heading is not None:
            opt = replace(opt, base=replace(b, heading_noise_rad_sqrt_s=heading[0]))
        return opt, heading, _predicted(theta, drives, plain, opt, clean, kappa)

    guessed_end = opt.base.end_exchange_um
    opt, heading, first = read_heading(opt)
    shape = _slip_and_end(theta, drives, plain, opt, period, first)
    opt = replace(opt, base=replace(opt.base, **{name: value for name, (value, _) in shape.items()}))
    if "end_exchange_um" in shape and abs(shape["end_exchange_um"][0] - guessed_end) > END_REREAD_UM:
        # the heading noise's seen-axis share was drawn at the guess: read it again at the ribbon's own
        opt, heading, first = read_heading(opt)
    measured = {**({"heading_noise_rad_sqrt_s": heading} if heading is not None else {}), **shape}
    doubt = heading_share_doubt(heading)

    def noise(theta: np.ndarray, drives: tuple[np.ndarray, ...],
              predicted: _Prediction | None = None) -> tuple[_Prediction, float, float, float, float]:
        """The windows' predictions at ``theta`` (``predicted`` where already made), and the diffusion and
        mobility std they leave, with errors (with every flip at its threshold: the twin draws its own heading
        noise, and picking each doubtful window's best outcome would take part of the diffusion for the flips'
        timing)."""
        if predicted is None:
            predicted = _predicted(theta, drives, plain, opt)
        growth = _growth(theta, drives, plain, opt, period, predicted, doubt)
        return (predicted, *_diffusion_and_mobility(growth, theta, plain, opt, predicted, jitter))

    mid = win.t0 + 0.5 * opt.horizon_s

    def path(theta: np.ndarray, drives: tuple[np.ndarray, ...], predicted: _Prediction, diff: float,
             mob: float, leave_out_s: float = 0.0) -> tuple[np.ndarray, np.ndarray] | None:
        """The mobility's path over the windows, smoothed from their speed factors, and its variance (None: too
        few windows move far enough to measure a factor); see :func:`mobility_path` for ``leave_out_s``."""
        factors = _factors(theta, plain, opt, predicted, diff, jitter)
        if factors is None:
            return None
        return mobility_path(mid[factors.use], factors.values, mid, mob, opt.base.mobility_tau_s,
                             factors.null_mean, opt.horizon_s, _pitch_regressors(drives, win, opt)[factors.use],
                             leave_out_s)

    predicted, diff, se_diff, mob, se_mob = noise(theta, drives, first)
    fitted = win
    for _ in range(MOBILITY_PATH_ROUNDS if mob > 0 and opt.held is None else 0):
        # the mobility drifts within the recording, and a fit with one speed scale reads its drift as the speed
        # curve wherever the pitches visited happen to follow it: fit again with the mobility's path taken as
        # known (the smoother stays near 1 for a small mobility)
        smoothed = path(theta, drives, predicted, diff, mob)
        if smoothed is None:
            break
        fitted = replace(win, scale=smoothed[0])
        theta, latency, jac = _solve_with_latency(theta, latency, cmd, fitted, opt, 40)
        drives = _drives(cmd, win, latency, opt.substep_s)
        predicted, diff, se_diff, mob, se_mob = noise(theta, drives)
    # the diffusion once more, from the windows with the mobility's path taken as known and only the path's own
    # variance as the mobility's share: one mobility std for every window took the recording's own drift of the
    # mobility partly for diffusion (plant 2001: 3.32 um/sqrt(s) for 2.60). Each window's path leaves out the
    # factors of the windows it overlaps: following them, it took part of their diffusion along (5050: 2.50 for
    # 2.99; now 3.05). Then the mobility given that diffusion
    smoothed = path(theta, drives, predicted, diff, mob, opt.horizon_s) if mob > 0 else None
    if smoothed is not None:
        scaled = replace(plain, scale=smoothed[0])
        growth = _growth(theta, drives, scaled, opt, period, _predicted(theta, drives, scaled, opt), doubt)
        if growth is not None:
            diff = _diffusion(growth, smoothed[1])
            se_diff = _diffusion_error(growth, smoothed[1], diff)
            mob, _, se_mob = _mobility(theta, plain, opt, predicted, diff, jitter)
    # the windows' factors spread about the recording's own speed scale, which the diffusion is read beside;
    # the twin and the speed curve's share take the long run's std. Where the base has a mobility map or a
    # ceiling, the spread is the whole factor's, whose share over a recording depends on where the swarm went:
    # left as the recording showed it (paper-rig variant 380's twin went from +17 % / +22 % to +26 % / +42 %)
    if not opt.base.mobility_structured:
        long_run = math.sqrt(span_variance_share(_span_s(win, opt), opt.horizon_s, opt.base.mobility_tau_s))
        mob, se_mob = mob / long_run, se_mob / long_run
    return _NoiseReads(theta, latency, jac, drives, fitted, predicted, diff, se_diff, mob, se_mob, jitter, se_jitter,
                       measured, opt)
