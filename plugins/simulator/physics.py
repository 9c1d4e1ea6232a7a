"""The physics of the virtual rig: a ribbon-like swarm and bouncing circular targets in a walled arena.

Pure code over plain state (no bus, no clock): :class:`Simulation` holds the state, ``advance`` integrates
it in fixed substeps, and the step functions below do one substep each. Walls are seen through the world's
clearance field (:class:`Walls`), sampled at the nearest pixel of a fine raster.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field, replace

import numpy as np

from swarmbus.config.world import World


@dataclass(frozen=True)
class SwarmModel:
    """The swarm's response to the field; lengths in um, times in s, angles in rad."""

    length_um: float = 200.0
    #: Speed at the largest stable pitch gamma_m; speed grows linearly with pitch from 0 up to it.
    v_max_um_s: float = 45.0
    gamma_m_rad: float = 1.0
    #: Past gamma_m the speed decays as exp(-(gamma - gamma_m) / gamma_decay) and the noise grows as
    #: 1 + (gamma - gamma_m) / gamma_decay: the ribbon loses its shape.
    gamma_decay_rad: float = 0.2
    tau_heading_s: float = 0.3
    tau_speed_s: float = 0.5
    #: Isotropic position noise while the field is on, as a diffusion: std sqrt(dt) * this per substep.
    noise_um_sqrt_s: float = 2.0
    heading_noise_rad_sqrt_s: float = 0.05
    #: Uniform fluid drift (um/s) and a cellular (vortex) flow of amplitude swirl_um_s and cell size swirl_cell_um.
    drift_um_s: tuple[float, float] = (0.0, 0.0)
    swirl_um_s: float = 0.0
    swirl_cell_um: float = 1000.0
    #: The swarm centre keeps at least this distance from every wall and the border (contact model).
    contact_radius_um: float = 100.0
    #: Contact ends (and a new contact can be counted) once the clearance exceeds the contact radius by this.
    release_um: float = 5.0
    #: Largest reorientation rate of the ribbon (rad/s) on top of the tau_heading_s lag; 0 = unlimited. The
    #: ribbon turns as a whole only as fast as its ends can be moved through the fluid, by the same rolling that
    #: moves the swarm and against a drag growing as l_s^3, so however far the field jumps it turns at most at
    #: about 2 * v_max / l_s (0.45 rad/s for 45 um/s and 200 um): a rate limit, not a lag.
    max_turn_rate_rad_s: float = 0.0
    #: Stiction of the reorientation (rad); 0 = none. The ribbon keeps its heading while the field is within
    #: this angle of its axis (the magnetic torque m * B * sin(angle) does not overcome its adhesion and friction
    #: on the substrate) and otherwise turns toward the field less this angle: a backlash in the steering.
    turn_deadband_rad: float = 0.0
    #: Relative std of a slowly varying mobility factor on v_max (an Ornstein-Uhlenbeck process of correlation
    #: time mobility_tau_s, started from its stationary law, so it also differs per seed); 0 = constant. The
    #: swarm's speed at a given pitch depends on how many particles the ribbon holds, its contact with the
    #: substrate and the fluid, which change during an experiment and from one swarm to the next.
    mobility_std: float = 0.0
    mobility_tau_s: float = 20.0
    #: Bound (um/s) of a lateral slip velocity, perpendicular to the heading: slip_max * tanh(z) for a unit
    #: Ornstein-Uhlenbeck z of correlation time slip_tau_s; 0 = none. A rolling ribbon that re-forms under the
    #: rotating field (particles joining and leaving its ends) does not roll exactly along its axis; this is a
    #: bounded, fast-varying disturbance entering exactly where the steering acts (matched).
    slip_max_um_s: float = 0.0
    slip_tau_s: float = 1.0
    #: The ribbon's axis is defined mod pi and it rolls either way along it (the field's rotation sense picks
    #: which), so a command more than pi/2 off the current direction of motion reverses the rolling sense
    #: instead of turning the ribbon through a half turn: it turns by at most pi/2. Always true of a ribbon,
    #: hence on by default; off gives a body with a head that has to turn round (the rig before this field).
    head_tail_symmetric: bool = True
    #: The rolling sense reverses only for a command more than pi/2 + this off the motion: reversing means
    #: stopping and rolling back, which the ribbon does only when the new direction lies clearly behind it;
    #: between pi/2 and pi/2 + this it turns. Without the margin, noisy commands near a right angle make the
    #: sense chatter every substep and the swarm stall.
    flip_margin_rad: float = 0.3
    #: Speed curve: v = v_max * (|gamma| / gamma_m) ** speed_exponent below gamma_m (1 = linear). A rolling
    #: ribbon's speed follows the rolling component of the field, which grows with the pitch but not
    #: necessarily linearly (slip on the substrate at small pitch makes it convex, exponent > 1).
    speed_exponent: float = 1.0
    #: Step-out: the field rotates at field_hz; a ribbon whose magnetic torque cannot follow rotations beyond
    #: step_out_hz slips behind the field and its mean rolling rate falls to f - sqrt(f^2 - f_so^2) (the
    #: asynchronous regime of a rotating magnetic body), so the speed is scaled by that over f. 0 = no step-out.
    field_hz: float = 10.0
    step_out_hz: float = 0.0
    #: Constant angle (rad, counter-clockwise) between the field direction and the direction of motion: a
    #: ribbon rolling on a tilted or anisotropic substrate, or one of slightly helical shape, does not roll
    #: exactly where the field points. 0 = none.
    motion_bias_rad: float = 0.0
    #: Relative std of a smooth spatial mobility map (a seeded sum of eight plane waves of wavelength about
    #: mobility_patch_um): the substrate's roughness and adhesion vary over the arena. 0 = uniform.
    mobility_patch_std: float = 0.0
    mobility_patch_um: float = 600.0
    #: Ceiling of the combined mobility factor (time process x spatial map); 0 = none. v_max is then the
    #: no-slip rolling speed (the field's rotation rate times the ribbon's rolling radius), a kinematic bound:
    #: a sticky patch, a thinner ribbon or a worse contact can only make the ribbon slip and roll slower, never
    #: faster. 1 = the swarm never exceeds v_max (plus what the flow, the slip and the noise add).
    mobility_ceiling: float = 0.0
    #: How much a misaligned ribbon loses of its speed; 0 = none. The field rolls the ribbon in the plane of
    #: alpha_d; while its axis is off that plane by an angle a (during a turn), only the projection cos(a) of
    #: the rolling drives it along its axis, so the speed falls by the factor 1 - this * (1 - max(cos a, 0)):
    #: a ribbon commanded round a sharp corner slows nearly to a stop until it has turned (1 = the full
    #: projection).
    alignment_speed_loss: float = 0.0
    #: Pull (um/s) toward gradient_toward_um (empty: no pull) by the field gradient of an imperfect coil
    #: system, growing linearly with the distance up to gradient_reach_um and constant beyond. 0 = none.
    gradient_pull_um_s: float = 0.0
    gradient_toward_um: tuple[float, ...] = ()
    gradient_reach_um: float = 1000.0
    #: Shape dynamics. The ribbon's centre line bends with curvature bend_follow * (turn rate / speed),
    #: limited to 1.5 / l_s, low-passed with bend_tau_s: a ribbon turning while it rolls follows the arc its
    #: ends roll along (bend_follow = 1: it lies on its own path), always so for a body of this size, hence
    #: on by default. Rendered in the frames, so the detected centre moves toward the inside of the turn.
    bend_follow: float = 1.0
    bend_tau_s: float = 0.5
    #: Relative std of the ribbon's length, an Ornstein-Uhlenbeck process of correlation time length_tau_s
    #: (particles join and leave the chain); 0 = constant. The length also changes with the pitch as
    #: 1 + length_pitch_gain * (|gamma| / gamma_m - 0.5): a steeper field stretches the rolling chain.
    length_std: float = 0.0
    length_tau_s: float = 10.0
    length_pitch_gain: float = 0.0
    #: Std (um) of the exchange of particles at the ends, an Ornstein-Uhlenbeck process of correlation time
    #: end_tau_s: one end grows while the other sheds, which moves the ribbon's visible centre along its axis
    #: (loose clumps are drawn beyond the shedding end); 0 = none.
    end_exchange_um: float = 0.0
    end_tau_s: float = 2.0
    #: Past gamma_m the ribbon breaks into 1 + floor(2 * (|gamma| - gamma_m) / gamma_decay) fragments in the
    #: frames (at most 4) and rejoins when the pitch comes back; always so for a ribbon, hence on by default.
    break_up: bool = True

    def mobility(self, z: float) -> float:
        """The factor on v_max for the mobility process's unit value ``z`` (at least 0.1)."""
        return max(0.1, 1.0 + self.mobility_std * z) if self.mobility_std > 0 else 1.0

    def whole_mobility(self, z: float, space_factor: float = 1.0) -> float:
        """The factor on v_max: the mobility process's at ``z`` times the mobility map's ``space_factor``,
        capped at the ceiling."""
        factor = self.mobility(z) * space_factor
        return min(factor, self.mobility_ceiling) if self.mobility_ceiling > 0 else factor

    @property
    def mobility_structured(self) -> bool:
        """True when the mobility is spread or capped beyond its time factor (a map or a ceiling)."""
        return self.mobility_patch_std > 0 or self.mobility_ceiling > 0

    @property
    def varies(self) -> bool:
        """True when a random plant variation (mobility or slip) is on, which draws from its own stream."""
        return self.mobility_std > 0 or self.slip_max_um_s > 0

    @property
    def shape_varies(self) -> bool:
        """True when the ribbon's length or ends fluctuate, which draws from a stream of its own."""
        return self.length_std > 0 or self.end_exchange_um > 0

    def commanded_speed(self, gamma_v_rad: float) -> tuple[float, float]:
        """Speed (signed: a negative pitch drives backwards) and noise factor for a pitch angle."""
        g = abs(gamma_v_rad)
        v_max = self.v_max_um_s * step_out_factor(self.field_hz, self.step_out_hz)
        if g <= self.gamma_m_rad:
            ratio = g / self.gamma_m_rad if self.gamma_m_rad > 0 else 0.0
            speed, factor = v_max * ratio ** self.speed_exponent, 1.0
        else:
            excess = (g - self.gamma_m_rad) / self.gamma_decay_rad
            speed, factor = v_max * math.exp(-excess), 1.0 + excess
        return math.copysign(speed, gamma_v_rad), factor

    def fragments(self, gamma_v_rad: float) -> int:
        """How many pieces the ribbon is in at this pitch (1 up to gamma_m; see break_up)."""
        g = abs(gamma_v_rad)
        if not self.break_up or g <= self.gamma_m_rad:
            return 1
        return min(4, 1 + int(2.0 * (g - self.gamma_m_rad) / self.gamma_decay_rad))

    def gradient(self, x_um: float, y_um: float) -> tuple[float, float]:
        """The field gradient's pull (um/s) at a point (or at arrays of points)."""
        if not self.gradient_pull_um_s or len(self.gradient_toward_um) != 2:
            return 0.0, 0.0
        dx, dy = self.gradient_toward_um[0] - x_um, self.gradient_toward_um[1] - y_um
        if np.ndim(dx):
            d = np.hypot(dx, dy)
            scale = np.where(d > 0, self.gradient_pull_um_s * np.minimum(1.0, d / self.gradient_reach_um)
                             / np.maximum(d, 1e-12), 0.0)
            return dx * scale, dy * scale
        d = math.hypot(dx, dy)
        if d <= 0:
            return 0.0, 0.0
        scale = self.gradient_pull_um_s * min(1.0, d / self.gradient_reach_um) / d
        return dx * scale, dy * scale

    def swirl(self, x_um: float, y_um: float) -> tuple[float, float]:
        """The cellular flow's velocity (um/s) at a point (or at arrays of points)."""
        if not self.swirl_um_s:
            return 0.0, 0.0
        k = math.pi / self.swirl_cell_um
        xp = np if np.ndim(x_um) else math  # plain floats for the simulation's state and messages
        return (self.swirl_um_s * xp.sin(k * x_um) * xp.cos(k * y_um),
                -self.swirl_um_s * xp.cos(k * x_um) * xp.sin(k * y_um))

    def drift(self, x_um: float, y_um: float) -> tuple[float, float]:
        """The fluid flow's velocity (um/s) at a point: the uniform drift and the cellular flow."""
        vx, vy = self.drift_um_s
        sx, sy = self.swirl(x_um, y_um)
        return vx + sx, vy + sy


def step_out_factor(field_hz: float, step_out_hz: float) -> float:
    """The mean rolling rate over the field's rate: 1 up to step-out, (f - sqrt(f^2 - f_so^2)) / f beyond."""
    if step_out_hz <= 0 or field_hz <= step_out_hz:
        return 1.0
    return (field_hz - math.sqrt(field_hz * field_hz - step_out_hz * step_out_hz)) / field_hz


class MobilityMap:
    """A smooth, seeded spatial mobility factor: 1 + std * (a sum of eight plane waves) / 2, at least 0.1."""

    def __init__(self, std: float, wavelength_um: float, rng: np.random.Generator) -> None:
        self.std = std
        angles = rng.uniform(0.0, math.pi, 8)
        k = 2.0 * math.pi / wavelength_um * rng.uniform(0.7, 1.3, 8)
        self.kx, self.ky = k * np.cos(angles), k * np.sin(angles)
        self.phase = rng.uniform(0.0, 2.0 * math.pi, 8)

    def __call__(self, x_um: float, y_um: float) -> float:
        if self.std <= 0:
            return 1.0
        # eight unit-amplitude cosines with random phases have variance 4: / 2 gives unit variance
        wave = float(np.cos(self.kx * x_um + self.ky * y_um + self.phase).sum()) / 2.0
        return max(0.1, 1.0 + self.std * wave)

    def unit_wave(self, x_um: np.ndarray, y_um: np.ndarray) -> np.ndarray:
        """The map's unit-variance wave (before its std and floor) at arrays of points."""
        x, y = np.asarray(x_um, float)[..., None], np.asarray(y_um, float)[..., None]
        return np.cos(self.kx * x + self.ky * y + self.phase).sum(axis=-1) / 2.0


@dataclass
class SwarmState:
    """Where the swarm is and how it moves; ``collisions`` counts wall contacts so far."""

    x_um: float
    y_um: float
    heading_rad: float = 0.0
    speed_um_s: float = 0.0
    in_contact: bool = False
    collisions: int = 0
    #: The unit processes behind the mobility factor and the slip (see SwarmModel.mobility_std, slip_max_um_s).
    mobility_z: float = 0.0
    slip_z: float = 0.0
    #: Shape: centre-line curvature (1/um, positive = bending to the left), the unit processes behind the
    #: length and the end exchange (see SwarmModel.bend_follow, length_std, end_exchange_um), the pitch.
    curvature_per_um: float = 0.0
    length_z: float = 0.0
    end_z: float = 0.0
    gamma_v_rad: float = 0.0


@dataclass(frozen=True)
class RibbonShape:
    """What the camera needs of the ribbon beyond its pose: bend, visible shift of the ends, pieces."""

    curvature_per_um: float = 0.0
    #: Shift of the visible ribbon along its axis (um, positive toward the heading) by the end exchange.
    end_shift_um: float = 0.0
    fragments: int = 1
    #: Loose clumps beyond the shedding end.
    loose: int = 0


def ribbon_length(swarm: SwarmState, model: SwarmModel) -> float:
    """The ribbon's current length (um): its nominal length with the pitch stretch and the fluctuation."""
    factor = 1.0
    if model.length_pitch_gain and model.gamma_m_rad > 0:
        factor += model.length_pitch_gain * (min(abs(swarm.gamma_v_rad), model.gamma_m_rad) / model.gamma_m_rad - 0.5)
    if model.length_std > 0:
        factor += model.length_std * swarm.length_z
    return model.length_um * max(0.3, factor)


def ribbon_shape(swarm: SwarmState, model: SwarmModel) -> RibbonShape:
    """The ribbon's shape now, for the camera."""
    shift = model.end_exchange_um * swarm.end_z
    loose = min(3, int(max(0.0, abs(swarm.end_z) - 0.5) * 2.0)) if model.end_exchange_um > 0 else 0
    return RibbonShape(swarm.curvature_per_um, shift, model.fragments(swarm.gamma_v_rad), loose)


@dataclass
class TargetState:
    """One circular target; it stops and turns inactive once tracked."""

    id: int
    x_um: float
    y_um: float
    vx_um_s: float
    vy_um_s: float
    radius_um: float
    active: bool = True
    tracked_ns: int | None = None


@dataclass(frozen=True)
class Drive:
    """The field as the swarm feels it: direction and pitch, or off."""

    alpha_d_rad: float = 0.0
    gamma_v_rad: float = 0.0
    enabled: bool = False


FIELD_OFF = Drive()


class Walls:
    """Fast clearance lookups (nearest pixel) and wall normals from a world's raster."""

    def __init__(self, world: World, um_per_px: float) -> None:
        raster = world.raster(um_per_px)
        self.s = raster.um_per_px
        self.height_um = world.height_um
        self.clearance_um = raster.clearance_um
        self.rows, self.cols = raster.clearance_um.shape

    def _index(self, x_um: float, y_um: float) -> tuple[int, int]:
        col = min(max(int(x_um / self.s), 0), self.cols - 1)
        row = min(max(int((self.height_um - y_um) / self.s), 0), self.rows - 1)
        return row, col

    def clearance(self, x_um: float, y_um: float) -> float:
        """Distance to the nearest wall or border (um); 0 in a wall and outside the arena."""
        if not (0.0 <= x_um <= self.cols * self.s and 0.0 <= y_um <= self.height_um):
            return 0.0
        return self.clearance_um.item(*self._index(x_um, y_um))

    def normal(self, x_um: float, y_um: float) -> tuple[float, float]:
        """Unit vector away from the nearest wall (the clearance gradient), or (0, 0) where it is flat."""
        r, c = self._index(x_um, y_um)
        cl = self.clearance_um
        gx = cl.item(r, min(c + 1, self.cols - 1)) - cl.item(r, max(c - 1, 0))
        gy = cl.item(max(r - 1, 0), c) - cl.item(min(r + 1, self.rows - 1), c)
        norm = math.hypot(gx, gy)
        return (gx / norm, gy / norm) if norm > 0 else (0.0, 0.0)

    def free_points(self, min_clearance_um: float) -> np.ndarray:
        """Pixel centres (um, shape (N, 2)) whose clearance is at least ``min_clearance_um``."""
        rows, cols = np.nonzero(self.clearance_um >= min_clearance_um)
        return np.stack([(cols + 0.5) * self.s, self.height_um - (rows + 0.5) * self.s], axis=1)


def swarm_start(world: World, walls: Walls, start_um: tuple[float, float] | None,
                contact_radius_um: float) -> tuple[float, float]:
    """Where a simulation starts the swarm: ``start_um`` (else the world's start, else the arena centre), or the
    nearest place with ``contact_radius_um`` clearance when that one is closer to a wall."""
    x, y = start_um or world.start_um or (world.width_um / 2, world.height_um / 2)
    if walls.clearance(x, y) >= contact_radius_um:
        return float(x), float(y)
    free = walls.free_points(contact_radius_um)
    if not len(free):
        raise ValueError(f"world {world.name!r} has no place with {contact_radius_um} um clearance for the swarm")
    i = int(np.argmin(np.hypot(free[:, 0] - x, free[:, 1] - y)))
    return float(free[i, 0]), float(free[i, 1])


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def step_swarm(swarm: SwarmState, drive: Drive, model: SwarmModel, walls: Walls, dt: float,
               noise: tuple[float, float, float], space_factor: float = 1.0) -> None:
    """Advance the swarm by ``dt`` in place; ``noise`` holds three standard normal draws (x, y, heading).

    The heading turns toward alpha_d and the speed toward the pitch's speed with first-order lags; with the
    field off the commanded speed is 0, there is no motion noise, and only the drift moves a stopped swarm.
    The model's optional effects enter here: the turn is cut by the stiction band and limited to the largest
    turn rate, the speed scaled by the mobility factor (and ``space_factor``, the mobility map's value here),
    the motion turned by the bias off the axis, the lateral slip and the gradient pull added to the drift;
    the mobility is capped by its ceiling and a ribbon off the field's plane loses speed (alignment loss).
    A head-tail symmetric ribbon commanded more than pi/2 (+ the flip margin) off its direction of motion
    reverses its rolling sense (heading + pi, speed, bend and end shift negated, so its velocity and shape are
    continuous)
    and turns the rest; the bend follows the commanded turn rate over the speed.
    A move that would bring the centre within the contact radius of a wall slides along the wall (its
    component into the wall removed) or, if that is blocked too, does not happen; both count as contact.
    """
    turn = 0.0
    if drive.enabled:
        v_cmd, factor = model.commanded_speed(drive.gamma_v_rad)
        v_cmd *= model.whole_mobility(swarm.mobility_z, space_factor)
        swarm.gamma_v_rad = drive.gamma_v_rad
        off = _wrap(drive.alpha_d_rad - swarm.heading_rad)
        if model.head_tail_symmetric and abs(off) > 0.5 * math.pi + model.flip_margin_rad:
            swarm.heading_rad = _wrap(swarm.heading_rad + math.pi)
            swarm.speed_um_s = -swarm.speed_um_s
            # the same ribbon, its axis read the other way: its bend, to the left of the heading, and its ends'
            # shift toward the heading change sign (kept, the picture jumped by twice the shift at every flip)
            swarm.curvature_per_um = -swarm.curvature_per_um
            swarm.end_z = -swarm.end_z
            off = _wrap(off - math.pi)
        if model.alignment_speed_loss > 0:
            v_cmd *= 1.0 - model.alignment_speed_loss * (1.0 - max(math.cos(off), 0.0))
        if model.turn_deadband_rad > 0:
            off = math.copysign(max(abs(off) - model.turn_deadband_rad, 0.0), off)
        turn = off * (1.0 - math.exp(-dt / model.tau_heading_s))
        if model.max_turn_rate_rad_s > 0:
            turn = max(-model.max_turn_rate_rad_s * dt, min(model.max_turn_rate_rad_s * dt, turn))
        swarm.heading_rad = _wrap(swarm.heading_rad + turn
                                  + factor * model.heading_noise_rad_sqrt_s * math.sqrt(dt) * noise[2])
        sigma = factor * model.noise_um_sqrt_s * math.sqrt(dt)
    else:
        v_cmd, sigma = 0.0, 0.0
    swarm.speed_um_s += (v_cmd - swarm.speed_um_s) * (1.0 - math.exp(-dt / model.tau_speed_s))
    fx, fy = model.drift(swarm.x_um, swarm.y_um)
    gx, gy = model.gradient(swarm.x_um, swarm.y_um)
    fx, fy = fx + gx, fy + gy
    if drive.enabled and model.slip_max_um_s > 0:
        slip = model.slip_max_um_s * math.tanh(swarm.slip_z)
        fx, fy = fx - slip * math.sin(swarm.heading_rad), fy + slip * math.cos(swarm.heading_rad)
    move = swarm.heading_rad + model.motion_bias_rad
    dx = (swarm.speed_um_s * math.cos(move) + fx) * dt + sigma * noise[0]
    dy = (swarm.speed_um_s * math.sin(move) + fy) * dt + sigma * noise[1]
    if model.bend_follow > 0:
        rate = turn / dt  # the commanded turn only: the heading noise does not bend the ribbon
        limit = 1.5 / model.length_um
        target = max(-limit, min(limit, model.bend_follow * rate / max(abs(swarm.speed_um_s), 5.0)))
        swarm.curvature_per_um += (target - swarm.curvature_per_um) * (1.0 - math.exp(-dt / model.bend_tau_s))
    _move_swarm(swarm, dx, dy, model, walls)


def _ou(z: float, tau_s: float, dt: float, draw: float) -> float:
    """One exact step of a unit-variance Ornstein-Uhlenbeck process of correlation time ``tau_s``."""
    a = math.exp(-dt / tau_s)
    return z * a + math.sqrt(1.0 - a * a) * draw


def step_variation(swarm: SwarmState, model: SwarmModel, dt: float, draws: tuple[float, float]) -> None:
    """Advance the swarm's mobility factor and slip process by ``dt``; ``draws`` are two standard normals."""
    if model.mobility_std > 0:
        swarm.mobility_z = _ou(swarm.mobility_z, model.mobility_tau_s, dt, draws[0])
    if model.slip_max_um_s > 0:
        swarm.slip_z = _ou(swarm.slip_z, model.slip_tau_s, dt, draws[1])


def step_shape(swarm: SwarmState, model: SwarmModel, dt: float, draws: tuple[float, float]) -> None:
    """Advance the ribbon's length and end-exchange processes by ``dt``; ``draws`` are two standard normals."""
    if model.length_std > 0:
        swarm.length_z = _ou(swarm.length_z, model.length_tau_s, dt, draws[0])
    if model.end_exchange_um > 0:
        swarm.end_z = _ou(swarm.end_z, model.end_tau_s, dt, draws[1])


def _move_swarm(swarm: SwarmState, dx: float, dy: float, model: SwarmModel, walls: Walls) -> None:
    r = model.contact_radius_um
    # Split long moves (large noise or drift) so no move skips over a thin wall.
    n = max(1, math.ceil(math.hypot(dx, dy) / (0.5 * walls.s)))
    blocked = False
    for _ in range(n):
        x, y = swarm.x_um + dx / n, swarm.y_um + dy / n
        if walls.clearance(x, y) < r:
            blocked = True
            nx, ny = walls.normal(x, y)
            into = (dx * nx + dy * ny) / n
            x, y = swarm.x_um + dx / n - min(into, 0.0) * nx, swarm.y_um + dy / n - min(into, 0.0) * ny
            if walls.clearance(x, y) < r:
                break
        swarm.x_um, swarm.y_um = x, y
    if blocked and not swarm.in_contact:
        swarm.collisions += 1
        swarm.in_contact = True
    elif not blocked and swarm.in_contact and walls.clearance(swarm.x_um, swarm.y_um) > r + model.release_um:
        swarm.in_contact = False


def step_target(target: TargetState, walls: Walls, dt: float) -> None:
    """Advance an active target by ``dt`` in place, reflecting its velocity specularly off walls.

    The reflection is about the wall normal, so the speed is kept exactly; where the reflected move is
    blocked too (a corner), the target reverses, which is always free since it came from there.
    """
    if not target.active:
        return
    r = target.radius_um
    x, y = target.x_um + target.vx_um_s * dt, target.y_um + target.vy_um_s * dt
    if walls.clearance(x, y) >= r:
        target.x_um, target.y_um = x, y
        return
    nx, ny = walls.normal(x, y)
    vn = target.vx_um_s * nx + target.vy_um_s * ny
    if vn < 0.0:
        target.vx_um_s -= 2.0 * vn * nx
        target.vy_um_s -= 2.0 * vn * ny
    x, y = target.x_um + target.vx_um_s * dt, target.y_um + target.vy_um_s * dt
    if walls.clearance(x, y) >= r:
        target.x_um, target.y_um = x, y
    else:
        target.vx_um_s, target.vy_um_s = -target.vx_um_s, -target.vy_um_s


def track(swarm: SwarmState, targets: list[TargetState], now_ns: int) -> list[TargetState]:
    """Deactivate and stop every active target whose circle holds the swarm centre; returns those."""
    hit = []
    for t in targets:
        if t.active and math.hypot(swarm.x_um - t.x_um, swarm.y_um - t.y_um) <= t.radius_um:
            t.active, t.vx_um_s, t.vy_um_s, t.tracked_ns = False, 0.0, 0.0, now_ns
            hit.append(t)
    return hit


@dataclass(frozen=True)
class Setup:
    """How a simulation starts: swarm pose, number and motion of the targets, and the integration grid."""

    start_um: tuple[float, float] | None = None
    start_heading_rad: float = 0.0
    n_targets: int = 3
    target_radius_um: float = 104.0
    target_speed_um_s: float = 16.0
    #: Random target starts keep at least this distance from the swarm start and their radius from walls.
    min_start_distance_um: float = 600.0
    substep_s: float = 0.01
    physics_um_per_px: float = 2.0


@dataclass
class Simulation:
    """The whole simulated state, integrated in fixed substeps; the same seed gives the same trajectory."""

    world: World
    model: SwarmModel = field(default_factory=SwarmModel)
    setup: Setup = field(default_factory=Setup)
    seed: int = 0

    def __post_init__(self) -> None:
        self.walls = Walls(self.world, self.setup.physics_um_per_px)
        # A third stream for the plant variations, so the others stay as they were when those are off.
        # A fourth for the shape and the mobility map (children keep their index, so the first three are as
        # they were before it existed).
        init_seq, motion_seq, variation_seq, shape_seq = np.random.SeedSequence(self.seed).spawn(4)
        init_rng = np.random.default_rng(init_seq)
        self.motion_rng = np.random.default_rng(motion_seq)
        self.variation_rng = np.random.default_rng(variation_seq)
        self.shape_rng = np.random.default_rng(shape_seq)
        self.mobility_map = MobilityMap(self.model.mobility_patch_std, self.model.mobility_patch_um, self.shape_rng)
        self.substep_ns = int(round(self.setup.substep_s * 1e9))
        self.time_ns = 0
        self.drive = FIELD_OFF
        #: Drives waiting for their time (ns), sorted: see :meth:`schedule`.
        self.pending: list[tuple[int, int, Drive]] = []
        self._scheduled = 0
        x, y = self._valid_start()
        self.swarm = SwarmState(x, y, heading_rad=self.setup.start_heading_rad)
        if self.model.varies:  # start the processes from their stationary laws: each seed a different swarm
            self.swarm.mobility_z, self.swarm.slip_z = self.variation_rng.standard_normal(2).tolist()
        if self.model.shape_varies:
            self.swarm.length_z, self.swarm.end_z = self.shape_rng.standard_normal(2).tolist()
        self.targets = self._initial_targets(init_rng)

    def _valid_start(self) -> tuple[float, float]:
        return swarm_start(self.world, self.walls, self.setup.start_um, self.model.contact_radius_um)

    def _initial_targets(self, rng: np.random.Generator) -> list[TargetState]:
        st = self.setup
        r = st.target_radius_um
        free = self.walls.free_points(r + self.walls.s)
        sx, sy = self.swarm.x_um, self.swarm.y_um
        free = free[np.hypot(free[:, 0] - sx, free[:, 1] - sy) >= max(st.min_start_distance_um, r)]
        given = [p for p in self.world.targets_um if self.walls.clearance(*p) >= r]
        targets: list[TargetState] = []
        for i in range(st.n_targets):
            if i < len(given):
                x, y = given[i]
            else:
                ok = np.ones(len(free), bool)
                for t in targets:  # no overlapping targets
                    ok &= np.hypot(free[:, 0] - t.x_um, free[:, 1] - t.y_um) >= 2 * r
                pool = free[ok] if ok.any() else free
                if not len(pool):
                    raise ValueError(f"world {self.world.name!r} has no free place for a target of radius {r} um")
                x, y = pool[rng.integers(len(pool))]
            angle = rng.uniform(-math.pi, math.pi)
            targets.append(TargetState(i, float(x), float(y), st.target_speed_um_s * math.cos(angle),
                                       st.target_speed_um_s * math.sin(angle), r))
        return targets

    def set_drive(self, drive: Drive) -> None:
        """The field from now on (applied from the next substep); drives scheduled for later still follow."""
        self.drive = drive

    def schedule(self, at_ns: int, drive: Drive) -> None:
        """The field from time ``at_ns`` on: it drives every substep that starts at or after ``at_ns``.

        This is how actuation latency enters: a command stamped t takes effect at t + latency. Drives
        scheduled for the same time apply in the order they were scheduled (the last one wins).
        """
        self._scheduled += 1
        bisect.insort(self.pending, (int(at_ns), self._scheduled, drive))

    def cancel_scheduled(self) -> None:
        """Forget every drive that has not taken effect yet."""
        self.pending.clear()

    def step(self) -> list[TargetState]:
        """One substep of swarm and targets, then tracking; returns the targets tracked in it."""
        while self.pending and self.pending[0][0] <= self.time_ns:
            self.drive = self.pending.pop(0)[2]
        dt = self.substep_ns / 1e9
        noise = tuple(self.motion_rng.standard_normal(3).tolist()) if self.drive.enabled else (0.0, 0.0, 0.0)
        if self.model.varies:
            step_variation(self.swarm, self.model, dt, tuple(self.variation_rng.standard_normal(2).tolist()))
        if self.model.shape_varies:
            step_shape(self.swarm, self.model, dt, tuple(self.shape_rng.standard_normal(2).tolist()))
        step_swarm(self.swarm, self.drive, self.model, self.walls, dt, noise, self.space_factor())
        for t in self.targets:
            step_target(t, self.walls, dt)
        self.time_ns += self.substep_ns
        return track(self.swarm, self.targets, self.time_ns)

    def space_factor(self) -> float:
        """The mobility map's factor where the swarm is (1 with a uniform substrate)."""
        return self.mobility_map(self.swarm.x_um, self.swarm.y_um) if self.model.mobility_patch_std > 0 else 1.0

    def mobility_factor(self) -> float:
        """The whole factor on v_max now: the mobility process's times the map's where the swarm is, capped."""
        return self.model.whole_mobility(self.swarm.mobility_z, self.space_factor())

    def advance(self, to_ns: int) -> list[TargetState]:
        """Integrate in whole substeps up to ``to_ns`` (a remainder waits for the next call)."""
        hit: list[TargetState] = []
        while self.time_ns + self.substep_ns <= to_ns:
            hit += self.step()
        return hit

    @property
    def length_um(self) -> float:
        """The ribbon's current length (um)."""
        return ribbon_length(self.swarm, self.model)

    @property
    def shape(self) -> RibbonShape:
        """The ribbon's current shape, for the camera."""
        return ribbon_shape(self.swarm, self.model)

    @property
    def done(self) -> bool:
        """True once every target is tracked (and there is at least one)."""
        return bool(self.targets) and not any(t.active for t in self.targets)


def with_contact_radius(model: SwarmModel, contact_radius_um: float) -> SwarmModel:
    """``model`` with the contact radius set, ``0`` meaning half the swarm length."""
    return replace(model, contact_radius_um=contact_radius_um or model.length_um / 2.0)
