"""The structure `swarmbus fit` takes as known from the base (docs/twin.md section 3): the twin inherits it, so
the fit models it instead of absorbing it. The bend moves the seen centre of a ribbon inside its turn; the
flows, the alignment loss and the stiction band shape the motion; the heading noise, slip and end exchange
are a known share of the prediction errors."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from support.cli import swarmbus
from support.plants import ARENA, Plant, excite
from support.rendered import identify_rendered
from swarmbus_plugins.simulator.identify import (
    SEEN_SHARE_DOUBT,
    FitOptions,
    _capped,
    _diffusion,
    _diffusion_error,
    _drives,
    _Growth,
    _heading_shares,
    _known_noise,
    _Noise,
    _window_noise,
    _Windows,
    _windows,
    fit,
    model_theta,
    seen_offset,
    seen_shift_gain,
    trajectory,
)
from swarmbus_plugins.simulator.physics import Drive, RibbonShape, Setup, Simulation, SwarmModel
from swarmbus_plugins.simulator.render import ribbon_centreline

from swarmbus.cli.fit import recorded_arrays
from swarmbus.contract.messages import Swarm

#: The true parameters of the plants below, in identify.NAMES order.
THETA = np.array([0.5, 0.6, 36.0, 1.0, 0.5, 0.0, 0.0, 0.0])


def _window_rms(rec, opt: FitOptions) -> float:
    """RMS position error (um) of the fit's model with THETA over 2 s windows of the recording."""
    win = _windows(rec.commands, rec.detections, opt, 0.0, 80.0, 2.0, 0.5)
    pred = trajectory(THETA, _drives(rec.commands, win, 0.2, opt.substep_s), win, opt)[..., :2]
    return float(np.sqrt(np.mean(np.sum((pred - win.obs) ** 2, axis=-1)[win.mask])))


def _straight_windows(n_win: int, steps: int) -> _Windows:
    """Windows a second apart, all starting at the origin heading along +x, observing nothing."""
    zero = np.zeros(n_win)
    return _Windows(t0=np.arange(n_win) * 1.0, x0=zero, y0=zero, h0=zero, hb=zero, burn=0,
                    obs=np.zeros((n_win, steps, 2)), mask=np.ones((n_win, steps), bool), every=5, steps=steps)


@pytest.mark.parametrize("kappa", [0.001, 0.004, 1.5 / 196.0, -0.004])
def test_the_seen_offset_is_the_mean_of_the_drawn_arc(kappa):
    pose = Swarm(stamp_ns=0, x_um=500.0, y_um=700.0, heading_rad=0.7, length_um=196.0)
    drawn = ribbon_centreline(pose, RibbonShape(curvature_per_um=kappa), 2000).mean(axis=0) - (500.0, 700.0)
    ox, oy = seen_offset(np.array([kappa]), np.array([0.7]), 196.0)
    assert math.hypot(*drawn) > 1.5  # a bend the camera sees
    assert math.hypot(ox[0] - drawn[0], oy[0] - drawn[1]) < 0.03 * math.hypot(*drawn)


@pytest.mark.parametrize("kappa", [0.0, 0.004, -1.5 / 196.0])
def test_an_end_exchange_moves_a_bent_ribbons_seen_centre_along_its_axis_by_the_arcs_gain(kappa):
    # the ends' exchange shifts the ribbon along its arc: on a bent arc its drawn centre moves along the axis by
    # less than the shift (0.91 of it at the shape's limit), which the end exchange's share and read draw
    pose = Swarm(stamp_ns=0, x_um=500.0, y_um=700.0, heading_rad=0.7, length_um=196.0)
    centre = {shift: ribbon_centreline(pose, RibbonShape(curvature_per_um=kappa, end_shift_um=shift), 4000).mean(axis=0)
              for shift in (-4.0, 4.0)}
    moved = (centre[4.0] - centre[-4.0]) / 8.0
    along, across = moved @ (math.cos(0.7), math.sin(0.7)), moved @ (-math.sin(0.7), math.cos(0.7))
    assert along == pytest.approx(float(seen_shift_gain(np.array(kappa), 196.0)), abs=0.002)
    assert abs(across) < 0.01


def test_the_seen_centre_of_a_bent_ribbon_is_predicted_and_the_reference_point_is_not_needed():
    # A turn-capped ribbon under the identification excitation, detected as the camera draws it (its bend moves
    # the centre by up to L / 16 ~ 12 um); the fit's model with the true parameters predicts that centre over
    # 2 s windows far better when it models the bend, as fitter.py does for a blob detector.
    model = replace(SwarmModel(), length_um=196.0, tau_heading_s=0.5, max_turn_rate_rad_s=0.6, v_max_um_s=36.0,
                    tau_speed_s=0.5, noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0)
    rec = excite(Plant(model, 0.2, 0.0), 3, 80.0, seen=True)
    rms = {rendered: _window_rms(rec, FitOptions(base=model, rendered=rendered)) for rendered in (False, True)}
    assert rms[False] > 2.0  # the bend is there to see
    assert rms[True] < 0.5 * rms[False]


def test_the_known_flows_alignment_loss_and_stiction_band_are_in_the_prediction():
    # A plant in a cellular flow with a gradient pull, losing speed when rolled off its axis and with a
    # stiction band: the fit's model with the true parameters predicts it over 2 s windows far better when the
    # base names those effects (as the paper rig does) than when it leaves them out.
    known = replace(SwarmModel(), tau_heading_s=0.5, max_turn_rate_rad_s=0.6, v_max_um_s=36.0, tau_speed_s=0.5,
                    noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.0, swirl_um_s=4.0, swirl_cell_um=600.0,
                    gradient_pull_um_s=2.0, gradient_toward_um=(4000.0, 0.0), gradient_reach_um=1500.0,
                    alignment_speed_loss=0.8, turn_deadband_rad=0.05)
    rec = excite(Plant(known, 0.2, 0.0), 4, 80.0)
    rms = {label: _window_rms(rec, FitOptions(base=base)) for label, base in (("ignored", SwarmModel()), ("known", known))}
    assert rms["ignored"] > 3.0
    assert rms["known"] < 0.3 * rms["ignored"]


def test_the_known_noise_draws_have_the_end_exchange_and_slip_they_are_given():
    # Windows on a straight line along +x: the end exchange moves the seen centre along the axis (its
    # difference since the start has variance 2 a^2 (1 - exp(-t / tau))); the slip across it (an integrated
    # Ornstein-Uhlenbeck velocity of bound s: tanh of a unit normal has a variance of about 0.39 s^2).
    n_win, steps, period = 400, 20, 0.1
    win = _straight_windows(n_win, steps)
    pred, axis = np.zeros((n_win, steps, 2)), np.zeros((n_win, steps))
    rng = np.random.default_rng(5)
    t = np.arange(1, steps + 1) * period
    # the same where the detected heading reads the ribbon the other way round (h0 = pi), as it does on a
    # seen ribbon rolling backwards along its axis: the start's offset is along the model's axis and cancels
    # (taken along h0, it doubled: 4 a^2 at the first step, 17 % of the paper rig's windows)
    # and where the model's rolling sense flips mid-window (its axis + pi from the 8th step on): a flip reads
    # the same ribbon the other way and does not move its ends (taken along the flipped axis, 4 a^2 after it)
    flipped = axis.copy()
    flipped[:, 7:] = np.pi
    for backwards, model_axis in ((False, axis), (True, axis), (False, flipped)):
        seen_from = replace(win, h0=np.full(n_win, np.pi)) if backwards else win
        ends = np.stack([_window_noise(rng, seen_from, pred, model_axis, period, _Noise(end_um=8.0, end_tau_s=2.0))
                         for _ in range(20)])
        along = np.mean(ends[..., 0] ** 2, axis=(0, 1))
        assert np.allclose(along, 2 * 64.0 * (1 - np.exp(-t / 2.0)), rtol=0.15), (backwards, along[:3])
        assert np.mean(ends[..., 1] ** 2) < 1e-12
    slips = np.stack([_window_noise(rng, win, pred, axis, period, _Noise(slip_um_s=10.0, slip_tau_s=3.0))
                      for _ in range(20)])
    across = np.mean(slips[..., 1] ** 2, axis=(0, 1))
    assert across[-1] == pytest.approx(0.39 * 100.0 * 2.0 ** 2, rel=0.25)  # nearly ballistic over 2 s << tau
    assert np.mean(slips[..., 0] ** 2) < 1e-12


#: The straight windows of the heading-noise tests below: 400 windows of 20 steps of 0.1 s at 40 um/s, and
#: the heading noise (rad/sqrt(s)) their known share draws.
N_WIN, STEPS, PERIOD, SIGMA = 400, 20, 0.1, 0.2
#: The lateral variance after the last step where the deviation random-walks: (v T)^2 sigma^2 T sum min(i, j).
WALK = (40.0 * PERIOD) ** 2 * SIGMA ** 2 * PERIOD * STEPS * (STEPS + 1) * (2 * STEPS + 1) / 6


def _lateral_at_the_end(noise: _Noise, capped: np.ndarray | None, rng: np.random.Generator) -> float:
    """The known share's mean squared lateral error after the last step of straight windows at 40 um/s."""
    win = _straight_windows(N_WIN, STEPS)
    pred = np.zeros((N_WIN, STEPS, 2))
    pred[..., 0] = 40.0 * PERIOD * np.arange(1, STEPS + 1)
    axis = np.zeros((N_WIN, STEPS))
    draws = np.stack([_window_noise(rng, win, pred, axis, PERIOD, noise, capped) for _ in range(20)])
    return float(np.mean(draws[:, :, -1, 1] ** 2))


def test_the_heading_noise_accumulates_while_the_turn_cap_binds():
    # A capped turn does not answer a heading deviation (the turn is at the cap whatever the deviation), so
    # the known heading noise's deviation random-walks there; relaxing with a 0.2 s lag it would be a small
    # fraction of that.
    rng = np.random.default_rng(6)
    noise = _Noise(heading=SIGMA, tau_heading_s=0.2)
    assert _lateral_at_the_end(noise, np.ones((N_WIN, STEPS), bool), rng) == pytest.approx(WALK, rel=0.15)
    assert _lateral_at_the_end(noise, None, rng) < 0.2 * WALK


def test_the_heading_noise_is_not_corrected_inside_the_stiction_band():
    # A heading turns only by its error to the command beyond the stiction band, so a deviation inside the
    # band is not corrected: where the model does not turn (it is inside the band too), the known heading
    # noise's deviation random-walks while inside the band and relaxes beyond it. A band wider than the
    # deviation ever gets leaves the random walk; the paper rig's 0.05 rad lies between it and no band. (On a
    # plant of the fit's model with 0.2 rad/sqrt(s) of heading noise and a 0.05 rad band, the share without
    # the band was 0.65-0.88 of the model's errors at the true parameters, with it 0.72-0.97.)
    rng = np.random.default_rng(6)
    lateral = {band: _lateral_at_the_end(_Noise(heading=SIGMA, tau_heading_s=0.2, turn_band_rad=band), None, rng)
               for band in (0.0, 0.05, 50.0)}
    assert lateral[50.0] == pytest.approx(WALK, rel=0.15)
    assert 1.3 * lateral[0.0] < lateral[0.05] < 0.7 * WALK, (lateral, WALK)


def test_the_heading_noise_is_answered_no_faster_than_the_turn_cap_allows():
    # The heading answers its noise's deviation as it answers a command: with the lag, but no faster than the
    # turn cap. Where the cap is small beside the noise, it and not the lag bounds the deviation (plant 6326:
    # the lag at its bound and a 0.35 rad/s cap; a deviation relaxing with the lag alone read the heading noise
    # 3.5 times too high). The draws of the heading noise's share follow the simulator's heading and lateral
    # position on a steady command, and with an unlimited turn rate the axis's is the 0.3-s lag's
    # Ornstein-Uhlenbeck variance.
    model = replace(SwarmModel(), tau_heading_s=0.02, max_turn_rate_rad_s=0.1, tau_speed_s=0.02,
                    noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.3, mobility_std=0.0)
    setup = Setup(start_um=(2000.0, 2000.0), start_heading_rad=0.0, n_targets=0, physics_um_per_px=20.0)
    seen = []
    for seed in range(300):
        sim = Simulation(ARENA, model, setup, seed=seed)
        sim.schedule(0, Drive(0.0, 0.5, True))
        sim.advance(2_000_000_000)
        seen.append((math.remainder(sim.swarm.heading_rad, math.pi), sim.swarm.y_um - 2000.0))
    simulated, lateral = np.mean(np.square(seen), axis=0)
    win = _straight_windows(100, 20)
    n = win.steps * win.every
    drives = (np.zeros((100, n)), np.full((100, n), 0.5), np.ones((100, n), bool), np.ones((100, n)))
    opt = FitOptions(base=model)
    theta = model_theta(model)
    shares = _heading_shares(theta, drives, win, opt, 0.3, trajectory(theta, drives, win, opt))[:, :, -1]
    drawn = float(np.mean(shares[..., 2] ** 2))
    assert drawn == pytest.approx(simulated, rel=0.25)
    assert float(np.mean(shares[..., 1] ** 2)) == pytest.approx(lateral, rel=0.25)
    unlimited = np.r_[0.3, 8.0, theta[2:]]
    clean = trajectory(unlimited, drives, win, opt)
    relaxed = float(np.mean(_heading_shares(unlimited, drives, win, opt, 0.3, clean)[:, :, -1, 2] ** 2))
    assert relaxed == pytest.approx(0.3 ** 2 * 0.3 / 2 * (1 - math.exp(-2 * 2.0 / 0.3)), rel=0.2)
    assert relaxed < 0.2 * drawn


def test_the_heading_noise_of_a_seen_ribbon_bends_it_as_its_corrections_turn_it():
    # A ribbon turning back from a deviation of its heading turns while it rolls, so it bends and its seen
    # centre moves across its axis; the model, turning only by the command, does not. With the paper rig's
    # heading noise (0.2 rad/sqrt(s)) and no other noise, the known share drawn with that bend accounts for
    # the errors of the model with the true parameters over 2 s windows; without it, for well under half (the
    # rest was read as diffusion: the paper rig's 1 um/sqrt(s) fitted 5.1 in-process, 3.9 on rendered frames).
    model = replace(SwarmModel(), length_um=196.0, tau_heading_s=0.5, max_turn_rate_rad_s=0.6, v_max_um_s=36.0,
                    tau_speed_s=0.5, noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.2)
    rec = excite(Plant(model, 0.2, 0.0), 7, 120.0, seen=True)
    opt = FitOptions(base=model, rendered=True)
    win = _windows(rec.commands, rec.detections, opt, 0.0, 120.0, 2.0, 0.5)
    traj = trajectory(THETA, _drives(rec.commands, win, 0.2, opt.substep_s), win, opt)
    pred, axis = traj[..., :2], traj[..., 2]
    err = np.sum((win.obs - pred) ** 2, axis=-1)
    measured = np.array([np.mean(err[win.mask[:, k], k]) for k in range(win.steps)])
    still = trajectory(np.r_[THETA[:2], 1e-9, THETA[3:]], _drives(rec.commands, win, 0.2, opt.substep_s), win, opt)
    period = 0.1
    capped = _capped(axis, win, 0.6, period)
    known = {}
    for label, noise in (("with the bend", _known_noise(opt, 0.5)),
                         ("without", replace(_known_noise(opt, 0.5), bend_follow=0.0))):
        rng = np.random.default_rng(8)
        draws = [_window_noise(rng, win, pred - still[..., :2], axis, period, noise, capped) for _ in range(8)]
        known[label] = np.mean([np.sum(d ** 2, axis=-1) for d in draws], axis=(0, 1))
    late = slice(win.steps // 2, None)
    ratio = {k: float(np.mean(v[late]) / np.mean(measured[late])) for k, v in known.items()}
    assert 0.7 < ratio["with the bend"] < 1.4, ratio
    assert ratio["without"] < 0.45, ratio


@pytest.mark.timeout(300)
@pytest.mark.parametrize("exchange_um", [0.0, 12.0])
def test_a_seen_ribbons_end_exchange_is_read_from_the_recording_whatever_the_base_guessed(exchange_um):
    # The end exchange moves a seen ribbon's centre along its axis, and its share saturates within its correlation
    # time where the diffusion's keeps growing; the slip moves it across. So the fit reads it beside them, where
    # it had taken the base's guess: a guess of 25 um for none made the diffusion read 0 and the twin noisier than
    # the swarm. The heading noise it fits (0.1 rad/sqrt(s)) stands beside it.
    model = replace(SwarmModel(), length_um=196.0, tau_heading_s=0.5, max_turn_rate_rad_s=0.6, v_max_um_s=36.0,
                    tau_speed_s=0.5, noise_um_sqrt_s=0.0, heading_noise_rad_sqrt_s=0.1, end_exchange_um=exchange_um)
    rec = excite(Plant(model, 0.2, 1.0), 7, 120.0, seen=True)
    for guess in (0.0, 25.0):
        r = fit(rec.commands, rec.detections, FitOptions(base=replace(model, end_exchange_um=guess), rendered=True))
        read, error = r.values["end_exchange_um"], r.stderr["end_exchange_um"]
        assert read == pytest.approx(exchange_um, abs=max(0.2 * exchange_um, 1.0)), (guess, read)
        assert abs(read - exchange_um) < 2.5 * error + 0.5
        assert 0.05 < r.values["heading_noise_rad_sqrt_s"] < 0.15


@pytest.mark.parametrize("off", [0.8, 1.2])
def test_a_seen_ribbons_diffusion_error_counts_a_known_share_off_by_its_doubt(off):
    """A seen ribbon's known share (its end exchange here, 8 um) is a guess at the lab's ribbon. Off by 20 %,
    it moves the diffusion (1 um/sqrt(s), 2 um^2 per axis over 2 s beside a share of 81 um^2) by more than the
    errors' own noise shows; the printed error counts that, so the truth stays within 2 of it (without the
    doubt: beyond 3, the error a few hundredths of the diffusion's swing)."""
    windows, steps, period = 300, 20, 0.1
    k = np.tile(np.arange(1, steps + 1), windows)
    t = k * period
    share = 2 * 64.0 * (1 - np.exp(-t / 2.0))
    x = np.stack([np.full(len(k), 4.0), 2.0 * t, (40.0 * t) ** 2, np.zeros(len(k))], axis=1)
    window = np.repeat(np.arange(windows), steps)
    rng = np.random.default_rng(0)
    y = (4 * 2.0 ** 2 + 2 * 1.0 ** 2 * t + off * share) * (1 + 0.1 * rng.standard_normal(len(t)))
    z = {}
    for doubt in (SEEN_SHARE_DOUBT, 0.0):
        growth = _Growth(x, y, share, share, window // 4, window, doubt)
        q = _diffusion(growth, 0.0)
        z[doubt] = abs(q - 1.0) / _diffusion_error(growth, 0.0, q)
    assert z[SEEN_SHARE_DOUBT] <= 2.0 and z[0.0] > 3.0, z


@pytest.mark.timeout(300)
def test_the_benchmarks_rendered_identification_run_is_the_one_swarmbus_up_records(tmp_path, port):
    # tools/bench_fit.py --seen fits rendered recordings made in one process (tests/support/rendered.py), twenty
    # times faster than through the bus; its figures are the rig's only if those are the rig's own messages,
    # the frames a busy camera drops included.
    identify = Path(__file__).resolve().parents[1] / "profiles" / "rig" / "identify.toml"
    profile = tmp_path / "identify-busy.toml"
    profile.write_text(f'extends = "{identify}"\n[nodes.sim.params]\ncamera_drop_share = 0.2\n')
    run = tmp_path / "identify.mcap"
    swarmbus("up", str(profile), "--duration", "20", "--record", str(run), "--port", str(port), check=True,
             timeout=240)
    commands, swarm = recorded_arrays(run)
    _, rec, _ = identify_rendered(profile, duration_s=20.0)
    n = len(swarm["t_s"])
    assert 120 <= n <= 180 and rec.detections.lost.sum() == 0
    det, cmd = rec.detections, rec.commands
    for name, mine in (("t_s", det.t_s), ("x_um", det.x_um), ("y_um", det.y_um), ("heading_rad", det.heading_rad)):
        np.testing.assert_array_equal(mine[:n], swarm[name], err_msg=name)
    m = len(commands["t_s"])
    for name, mine in (("t_s", cmd.t_s), ("alpha_rad", cmd.alpha_rad), ("gamma_rad", cmd.gamma_rad),
                       ("enabled", cmd.enabled)):
        np.testing.assert_array_equal(mine[:m], commands[name], err_msg=name)
