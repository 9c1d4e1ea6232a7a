"""The ``simulator`` actuator node: a thin wrapper over :mod:`.physics` and :mod:`.render`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import cv2
import msgspec
import numpy as np
from swarmbus_plugins.simulator.physics import (
    FIELD_OFF,
    Drive,
    Setup,
    Simulation,
    SwarmModel,
    SwarmState,
    TargetState,
    Walls,
    swarm_start,
)
from swarmbus_plugins.simulator.render import Camera, RenderOptions, encode_frame

from swarmbus.contract.frames import coil_angle
from swarmbus.contract.messages import Command, Frame, Swarm, Target, Truth
from swarmbus.contract.plugin import Plugin, param
from swarmbus.contract.streams import stream_rng

#: Mixed into the node's seed for the camera's dropped frames: a stream of their own, so that dropping frames
#: leaves the swarm, the targets and every delivered frame as they were.
FRAME_DROPS = 0xD509


@dataclass
class SimulatorParams:
    """Parameters of the simulator; lengths in um, times in s, angles in rad."""

    # swarm
    swarm_length_um: float = param(200.0, "length l_s of the ribbon swarm (um)", ge=1.0)
    swarm_width_um: float = param(60.0, "width of the ribbon as rendered (um)", ge=1.0)
    v_max_um_s: float = param(45.0, "speed at the largest stable pitch gamma_m (um/s)", ge=0.0)
    gamma_m_rad: float = param(1.0, "largest pitch at which the swarm stays stable (rad); speed is "
                               "v_max * gamma / gamma_m below it", ge=1e-6, le=math.pi / 2)
    gamma_decay_rad: float = param(0.2, "past gamma_m the speed falls as exp(-(gamma - gamma_m) / this) and "
                                   "the noise grows as 1 + (gamma - gamma_m) / this (rad)", ge=1e-6)
    tau_heading_s: float = param(0.3, "time constant of the heading's first-order lag toward alpha_d (s)", ge=1e-6)
    tau_speed_s: float = param(0.5, "time constant of the speed's first-order lag (s)", ge=1e-6)
    noise_um_sqrt_s: float = param(2.0, "position noise while the field is on, as diffusion (um/sqrt(s))", ge=0.0)
    heading_noise_rad_sqrt_s: float = param(0.05, "heading noise while the field is on (rad/sqrt(s))", ge=0.0)
    drift_um_s: list[float] = param([0.0, 0.0], "uniform fluid drift [vx, vy] (um/s), also with the field off")
    swirl_um_s: float = param(0.0, "amplitude of a cellular vortex flow added to the drift (um/s)", ge=0.0)
    swirl_cell_um: float = param(1000.0, "cell size of the vortex flow (um)", ge=1.0)
    contact_radius_um: float = param(0.0, "the swarm centre keeps this distance from walls (um); 0 = half the "
                                     "swarm length", ge=0.0)
    max_turn_rate_rad_s: float = param(0.0, "largest reorientation rate of the ribbon, on top of tau_heading_s "
                                       "(rad/s); 0 = unlimited", ge=0.0)
    turn_deadband_rad: float = param(0.0, "stiction of the reorientation: the heading holds while the field is "
                                     "within this angle of it, else turns toward the field less it (rad)", ge=0.0,
                                     le=math.pi / 2)
    mobility_std: float = param(0.0, "relative std of a slowly varying (Ornstein-Uhlenbeck) factor on v_max, "
                                "different per seed; 0 = constant", ge=0.0, le=1.0)
    mobility_tau_s: float = param(20.0, "correlation time of the mobility factor (s)", ge=1e-3)
    slip_max_um_s: float = param(0.0, "bound of a lateral slip velocity perpendicular to the heading, "
                                 "slip_max * tanh(unit Ornstein-Uhlenbeck) (um/s); 0 = none", ge=0.0)
    slip_tau_s: float = param(1.0, "correlation time of the lateral slip (s)", ge=1e-3)
    head_tail_symmetric: bool = param(True, "the ribbon's axis is mod pi: a command more than pi/2 off its motion "
                                      "reverses the rolling sense instead of a half turn")
    flip_margin_rad: float = param(0.3, "the rolling sense reverses only for a command more than pi/2 + this off "
                                   "the motion (rad)", ge=0.0, le=math.pi / 2)
    speed_exponent: float = param(1.0, "speed curve v = v_max * (|gamma| / gamma_m) ** this below gamma_m",
                                  ge=0.1, le=5.0)
    field_hz: float = param(10.0, "rotation frequency of the field (Hz), for the step-out", ge=0.0)
    step_out_hz: float = param(0.0, "step-out frequency: above it the speed falls to (f - sqrt(f^2 - f_so^2)) / f "
                               "of itself (Hz); 0 = none", ge=0.0)
    motion_bias_rad: float = param(0.0, "constant angle between the field direction and the motion (rad)",
                                   ge=-math.pi / 2, le=math.pi / 2)
    mobility_patch_std: float = param(0.0, "relative std of a smooth seeded spatial mobility map; 0 = uniform",
                                      ge=0.0, le=1.0)
    mobility_patch_um: float = param(600.0, "wavelength of the spatial mobility map (um)", ge=10.0)
    mobility_ceiling: float = param(0.0, "ceiling of the combined mobility factor (v_max the no-slip rolling speed, "
                                    "a kinematic bound); 0 = none", ge=0.0, le=10.0)
    alignment_speed_loss: float = param(0.0, "a ribbon whose axis is off the field direction by a loses this * "
                                        "(1 - max(cos a, 0)) of its speed; 0 = none", ge=0.0, le=1.0)
    gradient_pull_um_s: float = param(0.0, "pull of the field gradient toward gradient_toward_um (um/s)", ge=0.0)
    gradient_toward_um: list[float] = param([], "where the gradient pulls [x, y] (um); empty = no pull")
    gradient_reach_um: float = param(1000.0, "the pull grows linearly with the distance up to this (um)", ge=1.0)
    bend_follow: float = param(1.0, "the ribbon bends with this * turn rate / speed (1 = along its own path); "
                               "rendered in the frames; 0 = straight", ge=0.0, le=5.0)
    bend_tau_s: float = param(0.5, "time constant of the bend (s)", ge=1e-3)
    length_std: float = param(0.0, "relative std of the ribbon's length (Ornstein-Uhlenbeck); 0 = constant",
                              ge=0.0, le=0.5)
    length_tau_s: float = param(10.0, "correlation time of the length (s)", ge=1e-3)
    length_pitch_gain: float = param(0.0, "length factor 1 + this * (|gamma| / gamma_m - 0.5)", ge=-1.0, le=1.0)
    end_exchange_um: float = param(0.0, "std of the particle exchange at the ends, which shifts the visible "
                                   "ribbon along its axis (um); 0 = none", ge=0.0)
    end_tau_s: float = param(2.0, "correlation time of the end exchange (s)", ge=1e-3)
    break_up: bool = param(True, "past gamma_m the rendered ribbon breaks into pieces")
    start_um: list[float] = param([], "swarm start [x, y] (um); empty = the world's start_um, else the centre")
    start_heading_rad: float = param(0.0, "initial heading of the swarm (rad)")
    # targets
    n_targets: int = param(3, "number of mobile targets", ge=0)
    target_diameter_um: float = param(208.0, "diameter of every target (um)", ge=1.0)
    target_speed_um_s: float = param(16.0, "speed of every target until tracked (um/s)", ge=0.0)
    min_start_distance_um: float = param(600.0, "random target starts keep this distance from the swarm (um)",
                                         ge=0.0)
    # integration
    substep_s: float = param(0.01, "physics substep (s)", ge=1e-4, le=1.0)
    physics_um_per_px: float = param(2.0, "resolution of the clearance raster the physics uses (um/px)",
                                     ge=0.1, le=50.0)
    command_latency_s: float = param(0.0, "actuation latency: a command takes effect this long after its stamp "
                                     "(the stamp of the swarm detection it answers); one heard later acts from the next substep (s)",
                                     ge=0.0, le=10.0)
    watchdog_s: float = param(1.0, "switch the field off when no command arrived for this long (s); 0 = never",
                              ge=0.0)
    stop_when_done: bool = param(True, "ask the host to stop the run once every target is tracked")
    # camera
    camera_rotation_rad: float = param(0.0, "How the camera's axes sit on the coil's (swarmbus calibrate axes): a "
                                       "coil direction a appears in the image at this + (-a if camera_mirrored else "
                                       "a); commanded directions, in the image's frame, are turned back")
    camera_mirrored: bool = param(False, "The camera image is mirrored against the coil's axes (see "
                                  "camera_rotation_rad)")
    camera_mount_rad: float = param(0.0, "The simulated camera's true mount: the rendered arena is turned by this "
                                    "angle about its centre (the rig's calibration does not know it; see "
                                    "camera_rotation_rad)")
    camera_mount_mirrored: bool = param(False, "The simulated camera's image is mirrored (its true mount)")
    camera_fps: float = param(10.0, "frame rate of the simulated camera (frames/s); 0 = no frames", ge=0.0)
    camera_drop_share: float = param(0.0, "share of the camera's frames not delivered, at random (a busy camera "
                                     "PC or detector, as `swarmbus fit` measures on a rig's recording)",
                                     ge=0.0, le=0.95)
    um_per_px: float = param(5.0, "camera scale (um/px); the frame images the whole arena", ge=0.1, le=100.0)
    blur_px: float = param(1.0, "optical blur, Gaussian sigma (px)", ge=0.0)
    noise_std: float = param(2.0, "sensor noise, Gaussian std (grey levels)", ge=0.0)
    illumination: float = param(0.2, "illumination falls by this fraction from top-left to bottom-right",
                                ge=0.0, le=0.9)
    frame_format: str = param("jpeg", "frame encoding", choices=("jpeg", "png"))
    jpeg_quality: int = param(75, "JPEG quality", ge=1, le=100)


class Simulator(Plugin):
    """The virtual rig: a ribbon-like swarm and bouncing targets in the world's micromaze, seen by a camera.

    Swarm: a ribbon of length ``swarm_length_um`` (rendered ``swarm_width_um`` wide) whose centre moves along
    its heading; it starts at ``start_um`` (else the world's start_um, else the arena centre) with heading
    ``start_heading_rad``. With the field on (a ``command`` with ``enabled``) the heading turns toward
    ``alpha_d_rad`` and the speed toward v(gamma) = ``v_max_um_s`` * |gamma_v| / ``gamma_m_rad`` (signed: a
    negative pitch drives backwards), each with a first-order lag (``tau_heading_s``, ``tau_speed_s``). Past
    gamma_m the swarm degrades: v = v_max * exp(-(|gamma_v| - gamma_m) / ``gamma_decay_rad``) and the noise
    is scaled by 1 + (|gamma_v| - gamma_m) / gamma_decay. Gaussian noise enters as diffusion of the position
    (``noise_um_sqrt_s``) and of the heading (``heading_noise_rad_sqrt_s``) while the field is on. The fluid
    flow, ``drift_um_s`` plus a cellular vortex flow of amplitude ``swirl_um_s`` and cell size
    ``swirl_cell_um``, moves the swarm at all times. With the field off (no command yet, ``enabled = false``,
    or no command for ``watchdog_s``) the speed decays with its lag and the swarm stays where it is, up to
    the drift. Plant effects, all off by default (see :class:`~.physics.SwarmModel`): a largest turn rate
    ``max_turn_rate_rad_s`` and a stiction band ``turn_deadband_rad`` of the reorientation, a slowly varying
    mobility factor on v_max (``mobility_std``, ``mobility_tau_s``) and a bounded lateral slip velocity
    (``slip_max_um_s``, ``slip_tau_s``), drawn from a stream of their own. Ribbon physics (each field's
    physical reason is in :class:`~.physics.SwarmModel`): the axis is head-tail symmetric
    (``head_tail_symmetric``, on; it reverses beyond pi/2 + ``flip_margin_rad``), the ribbon bends along
    its turn (``bend_follow``, on) and breaks up past
    gamma_m (``break_up``, on) in the frames, the bend low-passed with ``bend_tau_s``; off by default: a speed
    curve exponent ``speed_exponent``, a step-out (``field_hz``, ``step_out_hz``), a ``motion_bias_rad``, a
    spatial mobility map (``mobility_patch_std``, ``mobility_patch_um``), a ceiling of the mobility
    (``mobility_ceiling``), a speed loss of a misaligned ribbon (``alignment_speed_loss``), a gradient pull
    (``gradient_pull_um_s`` toward ``gradient_toward_um`` within ``gradient_reach_um``), and fluctuations of
    the length (``length_std``, ``length_tau_s``, with the pitch ``length_pitch_gain``) and of the ends
    (``end_exchange_um``, ``end_tau_s``).

    Walls: the swarm centre never comes within ``contact_radius_um`` (default half the swarm length, the
    ribbon's reach) of a wall or the arena border, up to one pixel of the clearance raster the physics
    samples (``physics_um_per_px``). A move that would violate this slides along the wall (its component
    into the wall removed) or, if still blocked, does not happen; each new contact counts one collision (a
    contact ends once the centre is 5 um clear of the contact distance again).

    Targets: ``n_targets`` circles of ``target_diameter_um`` at ``target_speed_um_s``, started from seeded
    random free places (the world's targets_um first) at least ``min_start_distance_um`` from the swarm and
    apart from each other, in random directions. They bounce specularly off walls and the border (their
    speed is kept) and pass through each other. A target is tracked when the swarm centre is within its
    radius; it then turns inactive and stops. With ``stop_when_done`` the node asks the host to stop once
    every target is tracked.

    Time: each ``on_tick`` integrates from the previous tick to now in substeps of ``substep_s`` (a
    remainder carries to the next tick) and publishes ``truth`` (swarm, targets, collisions so far); at
    ``camera_fps`` it renders and publishes a ``frame``: the whole arena at ``um_per_px``, brightfield look
    (see :mod:`swarmbus_plugins.simulator.render`) with ``blur_px``, ``noise_std`` and ``illumination``,
    encoded as ``frame_format`` (JPEG at ``jpeg_quality``, or PNG); ``camera_drop_share`` of them, drawn from
    a stream of their own, are not delivered (a rig's busy detector, so a twin's loop meets it). A command
    received at time t drives the integration from its ``stamp_ns`` + ``command_latency_s`` on: from the first
    substep that starts then or later and is not integrated yet (under the sim clock a command answering the truth of tick t drives the
    interval after t, or from t + command_latency_s on). The stamp is the time of the detection the command
    answers, so this is the loop's latency from exposure to field, on top of the sample-and-hold of the
    clock step. On the paper's rig (10 fps camera, 10 Hz rotating field) it is about 0.1-0.2 s (see
    profiles/ab/circle-base.toml); the default 0 keeps the ideal rig. A disabled command (field off) is
    delayed alike; the watchdog judges the times commands arrive.
    Everything random is drawn from the node's seed.

    Rig calls: ``camera_mount_rad`` and ``camera_mount_mirrored`` are how the simulated camera is really mounted
    (the rendered arena is turned and mirrored about its centre); ``camera_rotation_rad`` and ``camera_mirrored``
    are the rig's calibration of that mount (`swarmbus calibrate axes`), which turns every commanded direction
    into the physics' frame, as the coil driver does. While a ``mode`` message names a node in control (a
    person's ``teleop``), only that node's commands count; a latched e-stop switches the field off and keeps it
    off.
    """

    name: ClassVar[str] = "simulator"
    kind: ClassVar[str] = "actuator"
    Params: ClassVar[type] = SimulatorParams
    inputs: ClassVar[tuple[str, ...]] = ("command", "mode")
    optional_inputs: ClassVar[tuple[str, ...]] = ("mode",)
    outputs: ClassVar[tuple[str, ...]] = ("frame", "truth")
    default_rate_hz: ClassVar[float] = 10.0
    reactive: ClassVar[bool] = False

    @classmethod
    def check_config(cls, params: Any, world: Any) -> list[str]:
        """What :meth:`start` would refuse (no world, a start in a wall, no room for the targets, a raster too
        large), as an error; a start that the physics moves off a wall, as a warning."""
        p: SimulatorParams = params
        if world is None:
            raise ValueError("the simulator needs a world: set [world] in the profile")
        if p.start_um and len(p.start_um) != 2:
            raise ValueError(f"start_um must be [x, y] in um, not {p.start_um}")
        if len(p.drift_um_s) != 2:
            raise ValueError(f"drift_um_s must be [vx, vy] in um/s, not {p.drift_um_s}")
        for key, scale in (("physics_um_per_px", p.physics_um_per_px), ("um_per_px", p.um_per_px)):
            pixels = (world.width_um / scale) * (world.height_um / scale)
            if pixels > MAX_RASTER_PX:
                raise ValueError(f"{key} = {scale:g} makes a raster of {pixels:.3g} pixels of the "
                                 f"{world.width_um:g} x {world.height_um:g} um world, more than {MAX_RASTER_PX:.0e}; "
                                 f"raise {key}")
        start = (float(p.start_um[0]), float(p.start_um[1])) if p.start_um else None
        if start is not None:
            from swarmbus.config.world import start_problem

            problem = start_problem(world, start)
            if problem:
                raise ValueError(f"start_um {problem}")
        setup = simulation_setup(p)
        # The swarm is placed as start() places it; the targets only as far as start() can fail: the first
        # random one needs a free place far enough from the swarm (later ones may overlap when space is short).
        walls = Walls(world, setup.physics_um_per_px)
        contact_um = swarm_model(p).contact_radius_um
        placed = swarm_start(world, walls, start, contact_um)
        r = setup.target_radius_um
        given_ok = [t for t in world.targets_um if walls.clearance(*t) >= r]
        if p.n_targets > len(given_ok):
            free = walls.free_points(r + walls.s)
            away_um = max(setup.min_start_distance_um, r)
            if not (np.hypot(free[:, 0] - placed[0], free[:, 1] - placed[1]) >= away_um).any():
                raise ValueError(f"world {world.name!r} has no free place for a target of radius {r} um at least "
                                 f"{away_um:g} um (min_start_distance_um) from the swarm")
        given = start or world.start_um or (world.width_um / 2, world.height_um / 2)
        if math.dist(given, placed) > 1e-6:
            return [f"the swarm start ({given[0]:g}, {given[1]:g}) um is closer than the contact radius "
                    f"{contact_um:g} um to a wall or the border, so the simulator starts it at the nearest place "
                    f"with that clearance, ({placed[0]:.0f}, {placed[1]:.0f}) um"]
        return []

    def start(self) -> None:
        p: SimulatorParams = self.params
        world = self.node.world
        if world is None:
            raise ValueError("the simulator needs a world: set [world] in the profile")
        if p.start_um and len(p.start_um) != 2:
            raise ValueError(f"simulator.params.start_um must be [x, y], not {p.start_um}")
        if len(p.drift_um_s) != 2:
            raise ValueError(f"simulator.params.drift_um_s must be [vx, vy], not {p.drift_um_s}")
        model = swarm_model(p)
        self.sim = Simulation(world, model, simulation_setup(p), seed=self.node.seed)
        self.camera = Camera(world, render_options(p), seed=self.node.seed + 1) if p.camera_fps > 0 else None
        self._frame_period_ns = int(round(1e9 / p.camera_fps)) if p.camera_fps > 0 else 0
        self._frame_drops = stream_rng(self.node.seed, FRAME_DROPS)
        self._next_frame_ns: int | None = None
        self._started = False
        self._command: Command | None = None
        self._warned_late = False
        self._command_ns = 0
        self._stop_requested = False
        self._estop = False
        self._controller = ""  # the node in control (``mode``); empty: any controller

    def on_estop(self, latched: bool, reason: str) -> None:
        """The virtual coil honours the rig's emergency stop like the real one: field off now, and kept off."""
        self._estop = latched
        if latched:
            self.sim.cancel_scheduled()
            self.sim.set_drive(FIELD_OFF)

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "mode":
            self._controller = msg.controller
            return
        if topic == "command" and (self._estop or (self._controller and msg.source != self._controller)):
            return
        if topic == "command":
            p = self.params
            if p.camera_rotation_rad or p.camera_mirrored:  # the rig's calibration turns commands into coil axes
                msg = msgspec.structs.replace(msg, alpha_d_rad=coil_angle(msg.alpha_d_rad, p.camera_rotation_rad,
                                                                          p.camera_mirrored))
            self._command = msg
            self._command_ns = self.node.now_ns()
            effect_ns = command_effect_ns(msg.stamp_ns, self.params.command_latency_s)
            if effect_ns < self.sim.time_ns and not self._warned_late:
                self._warned_late = True
                self.node.log.warning(
                    "a command stamped %.3f s arrived when the physics had reached %.3f s, after the %.3f s it was "
                    "due to act at; late commands act from the next substep. Make command_latency_s at least the "
                    "latency_s of the nodes between the camera and the controller.", msg.stamp_ns / 1e9,
                    self.sim.time_ns / 1e9, effect_ns / 1e9)
            self.sim.schedule(effect_ns, command_drive(msg))

    def _watchdog_expired(self, now_ns: int) -> bool:
        return (self._command is not None and self.params.watchdog_s > 0
                and now_ns - self._command_ns > self.params.watchdog_s * 1e9)

    def on_tick(self, now_ns: int) -> None:
        sim = self.sim
        if not self._started:
            sim.time_ns = now_ns
            self._started = True
        else:
            # The watchdog is judged at the start of the interval: a command heard by then drives all of it.
            if self._watchdog_expired(sim.time_ns):
                sim.cancel_scheduled()
                sim.set_drive(FIELD_OFF)
            sim.advance(now_ns)
        parents = [self._command] if self._command is not None else []
        self.node.publish("truth", truth_message(now_ns, sim.swarm, sim.targets, sim.length_um), parents)
        if self.camera is not None and (self._next_frame_ns is None or now_ns >= self._next_frame_ns):
            self._publish_frame(now_ns, parents)
            base = now_ns if self._next_frame_ns is None else self._next_frame_ns
            self._next_frame_ns = base + self._frame_period_ns
            if self._next_frame_ns <= now_ns:  # ticks slower than the camera: no burst of late frames
                self._next_frame_ns = now_ns + self._frame_period_ns
        if self.params.stop_when_done and sim.done and not self._stop_requested:
            self._stop_requested = True
            self.node.request_stop("all targets tracked")

    def _publish_frame(self, now_ns: int, parents: list[Any]) -> None:
        sim = self.sim
        s = sim.swarm
        pose = Swarm(stamp_ns=now_ns, x_um=s.x_um, y_um=s.y_um, heading_rad=s.heading_rad,
                     length_um=sim.length_um)
        image = mount_image(self.camera.render(pose, [target_message(t) for t in sim.targets], sim.shape),
                            self.params.camera_mount_rad, self.params.camera_mount_mirrored)
        share = self.params.camera_drop_share
        if share and self._frame_drops.random() < share:  # after rendering: the sensor noise's draws go on
            return
        data = encode_frame(image, self.params.frame_format, self.params.jpeg_quality)
        self.node.publish("frame", Frame.from_bytes(now_ns, data, self.params.frame_format), parents)


def command_drive(cmd: Command) -> Drive:
    """The field a command asks for."""
    return Drive(cmd.alpha_d_rad, cmd.gamma_v_rad, True) if cmd.enabled else FIELD_OFF


def mount_image(image: np.ndarray, rotation_rad: float, mirrored: bool, background: int = 200) -> np.ndarray:
    """The arena's image as a camera mounted at ``rotation_rad`` (and ``mirrored``) about its centre sees it: a
    direction at angle a (y up) appears at rotation + (-a if mirrored else a)."""
    if rotation_rad == 0.0 and not mirrored:
        return image
    rows, cols = image.shape[:2]
    cx, cy = (cols - 1) / 2.0, (rows - 1) / 2.0
    c, s = math.cos(rotation_rad), math.sin(rotation_rad)
    flip_y = np.diag([1.0, -1.0])  # pixel rows run down, the arena's y up
    mirror = flip_y if mirrored else np.eye(2)
    m = flip_y @ np.array([[c, -s], [s, c]]) @ mirror @ flip_y  # pixels -> pixels, about the centre
    affine = np.hstack([m, (np.array([cx, cy]) - m @ np.array([cx, cy]))[:, None]])
    return cv2.warpAffine(image, affine, (cols, rows), flags=cv2.INTER_LINEAR, borderValue=background)


#: Largest raster (pixels) of the world that the physics or the camera may need; beyond it a node runs out of memory.
MAX_RASTER_PX = 4e7


def simulation_setup(p: SimulatorParams) -> Setup:
    """How a simulation with these parameters starts (swarm pose, targets, integration grid)."""
    return Setup(start_um=(p.start_um[0], p.start_um[1]) if p.start_um else None,
                 start_heading_rad=p.start_heading_rad, n_targets=p.n_targets,
                 target_radius_um=p.target_diameter_um / 2.0, target_speed_um_s=p.target_speed_um_s,
                 min_start_distance_um=p.min_start_distance_um, substep_s=p.substep_s,
                 physics_um_per_px=p.physics_um_per_px)


def render_options(p: SimulatorParams) -> RenderOptions:
    """How a simulator's camera draws its frames (also what the fit's view of the bend is measured with)."""
    return RenderOptions(p.um_per_px, p.blur_px, p.noise_std, p.illumination, p.swarm_width_um)


def swarm_model(p: SimulatorParams) -> SwarmModel:
    """The swarm model a simulator's parameters describe (also what the gain tuner simulates)."""
    return SwarmModel(
        length_um=p.swarm_length_um, v_max_um_s=p.v_max_um_s, gamma_m_rad=p.gamma_m_rad,
        gamma_decay_rad=p.gamma_decay_rad, tau_heading_s=p.tau_heading_s, tau_speed_s=p.tau_speed_s,
        noise_um_sqrt_s=p.noise_um_sqrt_s, heading_noise_rad_sqrt_s=p.heading_noise_rad_sqrt_s,
        drift_um_s=(p.drift_um_s[0], p.drift_um_s[1]), swirl_um_s=p.swirl_um_s, swirl_cell_um=p.swirl_cell_um,
        contact_radius_um=p.contact_radius_um or p.swarm_length_um / 2.0,
        max_turn_rate_rad_s=p.max_turn_rate_rad_s, turn_deadband_rad=p.turn_deadband_rad,
        mobility_std=p.mobility_std, mobility_tau_s=p.mobility_tau_s, slip_max_um_s=p.slip_max_um_s,
        slip_tau_s=p.slip_tau_s, head_tail_symmetric=p.head_tail_symmetric,
        flip_margin_rad=p.flip_margin_rad, speed_exponent=p.speed_exponent,
        field_hz=p.field_hz, step_out_hz=p.step_out_hz, motion_bias_rad=p.motion_bias_rad,
        mobility_patch_std=p.mobility_patch_std, mobility_patch_um=p.mobility_patch_um,
        mobility_ceiling=p.mobility_ceiling, alignment_speed_loss=p.alignment_speed_loss,
        gradient_pull_um_s=p.gradient_pull_um_s, gradient_toward_um=tuple(p.gradient_toward_um),
        gradient_reach_um=p.gradient_reach_um, bend_follow=p.bend_follow, bend_tau_s=p.bend_tau_s,
        length_std=p.length_std, length_tau_s=p.length_tau_s, length_pitch_gain=p.length_pitch_gain,
        end_exchange_um=p.end_exchange_um, end_tau_s=p.end_tau_s, break_up=p.break_up)


def command_effect_ns(stamp_ns: int, latency_s: float) -> int:
    """When a command stamped ``stamp_ns`` takes effect with ``latency_s`` (the physics starts it at the first
    substep from then on that is not integrated yet)."""
    return int(stamp_ns) + int(round(latency_s * 1e9))


def target_message(t: TargetState) -> Target:
    """A physics target as a :class:`swarmbus.messages.Target`."""
    return Target(id=t.id, x_um=t.x_um, y_um=t.y_um, radius_um=t.radius_um, active=t.active,
                  vx_um_s=t.vx_um_s, vy_um_s=t.vy_um_s)


def truth_message(now_ns: int, swarm: SwarmState, targets: list[TargetState], length_um: float) -> Truth:
    """The ground truth at ``now_ns``."""
    pose = Swarm(stamp_ns=now_ns, x_um=swarm.x_um, y_um=swarm.y_um, heading_rad=swarm.heading_rad,
                 length_um=length_um, confidence=1.0)
    return Truth(stamp_ns=now_ns, swarm=pose, targets=[target_message(t) for t in targets],
                 collisions=swarm.collisions)
