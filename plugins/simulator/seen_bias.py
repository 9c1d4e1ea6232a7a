"""A seen ribbon's diffusion read, corrected by the bias the same read shows on its own twin (a parametric
bootstrap).

Where a camera sees the ribbon, what the fit's model leaves out of the windows' errors (flips that the heading
noise times differently, its interplay with the end exchange, the stiction band and the turn cap) has no column
of its own in the growth regressions, so the diffusion takes it: on 32 rendered paper-rig variants it read
+2.0 um/sqrt(s) high on every one (docs/twin.md, section 5). No single effect carries it, so it is not modelled
away; it is measured. The twin (the base's simulator with the fitted plant) is replayed under the recording's
own commands through the base's camera and blob detector (:func:`replay_rendered`), its noise read at its known
plant (``FitOptions.held``), and the diffusion corrected by what the same read does on the twin
(:func:`corrected`): the classical bootstrap bias correction, 2 x read - the twins' read, taken in the variance
(where the excess adds) and averaged over ``REPLAY_SEEDS`` replays, each with draws of its own. Beside the
corrected diffusion the fitter then reads the slip and the end exchange again, and the diffusion beside them
(``REREAD``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from swarmbus_plugins.detectors.blob import BlobDetector, BlobParams
from swarmbus_plugins.simulator.identify import Commands, Detections, frame_grid, in_time_order
from swarmbus_plugins.simulator.node import (
    FRAME_DROPS,
    SimulatorParams,
    command_effect_ns,
    render_options,
    simulation_setup,
    swarm_model,
)
from swarmbus_plugins.simulator.physics import FIELD_OFF, Drive, Simulation
from swarmbus_plugins.simulator.render import Camera, decode_frame, encode_frame

from swarmbus.config.world import World
from swarmbus.contract.messages import Swarm
from swarmbus.contract.streams import stream_rng
from swarmbus.contract.testing import LocalNode

#: The reads corrected: a seen ribbon's diffusion. The slip's bound reads 13 % low beside it, but its twin did not
#: show that bias (corrected as the diffusion is, 32 variants read it 1.59 um/s low instead of 1.28), nor the end
#: exchange a bias beyond its noise: they are read again beside the corrected diffusion instead (REREAD).
CORRECTED = ("noise_um_sqrt_s",)
#: What is read again beside the corrected diffusion (``FitOptions.seen_diffusion_um_sqrt_s``), the diffusion last:
#: read beside the diffusion, the slip took its share (on 12 rendered paper-rig variants it read 16 % low, and 3 %
#: high beside the corrected diffusion; the end exchange 3 % low and 6 % high), and the diffusion the slip's.
REREAD = ("slip_max_um_s", "end_exchange_um", "noise_um_sqrt_s")
#: The replays' seeds (fixed: a fit is deterministic), each a recording of the twin with its own draws: one
#: twin's bias is as noisy as a read (on paper-rig variants it ranged from -1 to 18 um^2/s), and a second
#: halves its variance. A second twin at the first's correction, with the same draws, read the same bias within
#: 1-3 um^2/s on nine variants: the bias hardly grows with the twin's diffusion.
REPLAY_SEEDS = (1, 2)
#: The open arena's margin around the recorded track (um): the twin's path drifts from the recording's under the
#: same commands (on a rendered paper-rig variant, 86 um at the median and 220 at most over 300 s), and the
#: replay must keep it in view.
REPLAY_MARGIN_UM = 1000.0
#: How far beyond the ribbon's length and width the replay's frames are coded as the node codes them (um): the
#: detector's window around the swarm and its measuring reach lie within.
ENCODED_MARGIN_UM = 200.0


def replay_arena(det: Detections, period_um: float, margin_um: float = REPLAY_MARGIN_UM
                 ) -> tuple[World, tuple[float, float]]:
    """An open arena that holds the recording's detected track (``det.lost`` marks every detection without a
    position) with at least ``margin_um`` on every side, and the offset (um) that moves the track into it, a
    whole number of the flows' periods ``period_um`` (the cellular flow's) so that the swarm meets the flows it
    met. The fitter does not know the recording's walls, and the noise reads leave wall contacts out."""
    x, y = det.x_um[~det.lost], det.y_um[~det.lost]
    offset = tuple(period_um * math.ceil(max(0.0, margin_um - float(low)) / period_um) for low in (x.min(), y.min()))
    size = (float(x.max()) + offset[0] + margin_um, float(y.max()) + offset[1] + margin_um)
    return World("replay", size), (offset[0], offset[1])


def replay_rendered(cmd: Commands, det: Detections, sim: SimulatorParams, blob: BlobParams,
                    seed: int = REPLAY_SEEDS[0]) -> tuple[Commands, Detections]:
    """The recording's commands replayed open loop on the simulator ``sim`` (the twin) from the recording's
    first detected pose, seen by its camera at the recording's frame times and detected by the blob detector
    ``blob``, as the simulator node and the detector do it (commands act at their stamp plus the simulator's
    latency; frames encoded as the node encodes them; the twin's dropped frames dropped), in the arena of
    :func:`replay_arena` (the gradient's pull moved with the track). The camera is mounted straight and the
    detector calibrated to it: the mount turns the picture, not what a detector sees of it."""
    cmd, det = in_time_order(cmd, det)
    world, (dx, dy) = replay_arena(det, 2.0 * sim.swirl_cell_um if sim.swirl_um_s else 1.0)
    toward = [sim.gradient_toward_um[0] + dx, sim.gradient_toward_um[1] + dy] if sim.gradient_toward_um else []
    sim = replace(sim, camera_mount_rad=0.0, camera_mount_mirrored=False, n_targets=0, gradient_toward_um=toward)
    first = int(np.flatnonzero(~det.lost)[0])
    t0 = float(det.t_s[first])
    setup = replace(simulation_setup(sim), start_um=(float(det.x_um[first]) + dx, float(det.y_um[first]) + dy),
                    start_heading_rad=float(np.nan_to_num(det.heading_rad[first])))
    physics = Simulation(world, swarm_model(sim), setup, seed=seed)
    camera = Camera(world, render_options(sim), seed=seed + 1)
    params = replace(blob, um_per_px=sim.um_per_px, origin_um=[0.0, 0.0], flip="none", walls="none",
                     reference_image="")
    detector = BlobDetector(params, LocalNode("replay", world=world, seed=seed))
    detector.start()
    drops = stream_rng(seed, FRAME_DROPS)
    before = np.flatnonzero(cmd.t_s <= t0)
    if len(before):
        physics.schedule(0, _drive(cmd, int(before[-1])))
    for i in np.flatnonzero(cmd.t_s > t0):
        physics.schedule(command_effect_ns(int(round((cmd.t_s[i] - t0) * 1e9)), sim.command_latency_s),
                         _drive(cmd, int(i)))
    period = frame_grid(det.t_s)[1]
    frames = t0 + period * np.arange(int(math.floor((det.t_s[-1] - t0) / period + 1e-6)) + 1)
    out = []
    for t in frames:
        now = int(round((t - t0) * 1e9))
        physics.advance(now)
        if sim.camera_drop_share and drops.random() < sim.camera_drop_share:
            continue
        s = physics.swarm
        pose = Swarm(stamp_ns=now, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad, length_um=physics.length_um)
        image = camera.render(pose, [], physics.shape)
        found, _ = detector.detect(_encoded_near(image, s.x_um, s.y_um, world.height_um, sim), now)
        out.append((t, found.x_um - dx, found.y_um - dy, found.heading_rad, found.lost))
    d = np.array(out, float)
    return cmd, Detections(d[:, 0], d[:, 1], d[:, 2], d[:, 3], d[:, 4] > 0)


def _encoded_near(image: np.ndarray, x_um: float, y_um: float, height_um: float, sim: SimulatorParams) -> np.ndarray:
    """The frame as the node's encoding leaves it, around the swarm at (x_um, y_um): a JPEG's 8 x 8 blocks are
    coded each on its own, so the blocks around the swarm, cut on the block grid and coded alone, decode to the
    whole frame's pixels there, at a hundredth of the cost of a replay arena's whole frame (1200 x 1200 px: 10 ms).
    Beyond them the frame keeps its sensor noise uncoded, where the detector finds nothing either way. PNG is
    lossless."""
    if sim.frame_format != "jpeg":
        return image
    reach = (sim.swarm_length_um + sim.swarm_width_um + ENCODED_MARGIN_UM) / sim.um_per_px
    col, row = x_um / sim.um_per_px, (height_um - y_um) / sim.um_per_px
    rows, cols = image.shape
    c0, r0 = (max(0, int(math.floor((v - reach) / 8.0)) * 8) for v in (col, row))
    c1, r1 = min(cols, int(math.ceil((col + reach) / 8.0)) * 8), min(rows, int(math.ceil((row + reach) / 8.0)) * 8)
    if c0 < c1 and r0 < r1:
        image[r0:r1, c0:c1] = decode_frame(encode_frame(np.ascontiguousarray(image[r0:r1, c0:c1]), "jpeg",
                                                        sim.jpeg_quality))
    return image


def _drive(cmd: Commands, i: int) -> Drive:
    """The field recorded command ``i`` asks for."""
    return Drive(float(cmd.alpha_rad[i]), float(cmd.gamma_rad[i]), True) if cmd.enabled[i] else FIELD_OFF


def corrected(read: dict[str, float], twin_reads: list[dict[str, float]],
              twin_stderrs: list[dict[str, float]]) -> dict[str, float]:
    """The reads of CORRECTED less the bias their twins showed (each twin's plant is the reads, so its bias is its
    read less the read; the bias is their mean), in the variance: v^2 = read^2 - mean(twin_read^2 - read^2), at
    least 0. Names a read lacks, or no twin could read (an infinite error), stay as read. Their errors are those
    of the reads made again beside them (REREAD)."""
    values = {}
    for name in CORRECTED:
        twins = [r[name] for r, e in zip(twin_reads, twin_stderrs, strict=True)
                 if name in r and math.isfinite(e.get(name, math.inf))]
        if name in read and twins:
            bias = float(np.mean(np.square(twins))) - read[name] ** 2
            values[name] = math.sqrt(max(read[name] ** 2 - bias, 0.0))
    return values
