"""The `coil` actuator node: commands to a rotating field, to limited coil currents, to an output backend."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from swarmbus_plugins.coil.backends import BACKENDS, Backend, DryRunBackend, NidaqBackend, SerialBackend
from swarmbus_plugins.coil.failsafe import Failsafe
from swarmbus_plugins.coil.field import CONVENTIONS, currents_for_field, field_vector, limit_currents
from swarmbus_plugins.coil.safety import Safety

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.frames import coil_angle
from swarmbus.contract.messages import Coil, Command, Swarm
from swarmbus.contract.plugin import Plugin, param


@dataclass
class CoilParams:
    field_mT: float = param(10.0, "Magnitude of the rotating field (the paper: 10 mT)", ge=0)
    frequency_hz: float = param(10.0, "Rotation frequency of the field (the paper: 10 Hz)", ge=0)
    convention: str = param("pitched", "How alpha_d and gamma_v place the rotation plane (see the model)",
                            choices=CONVENTIONS)
    sense: int = param(1, "Sense of rotation: +1 right-handed about the rotation axis, -1 reversed",
                       choices=(1, -1))
    coil_mT_per_A: list[float] = param([2.0, 2.0, 2.0], "Field per ampere of the x, y and z coil pairs")
    max_current_A: list[float] = param([8.0, 8.0, 8.0], "Largest |current| per axis; larger fields are scaled down",
                                     ge=0)
    max_slew_A_s: list[float] = param([2000.0, 2000.0, 2000.0], "Largest |dI/dt| per axis in A/s", ge=0)
    camera_rotation_rad: float = param(0.0, "How the camera's axes sit on the coil's (swarmbus calibrate axes): a "
                                       "coil direction a appears in the image at this + (-a if camera_mirrored else "
                                       "a); commanded directions, in the image's frame, are turned back")
    camera_mirrored: bool = param(False, "The camera image is mirrored against the coil's axes (see "
                                  "camera_rotation_rad)")
    watchdog_s: float = param(0.5, "Field off when no command arrived for this long", ge=0)
    lost_timeout_s: float = param(1.0, "Field off when the swarm has been reported lost for longer", ge=0)
    max_command_age_s: float = param(0.5, "Ignore a command whose stamp is older than this on arrival "
                                          "(late delivery after a link outage), or further than this in the "
                                          "future (a wrong clock); 0 accepts any", ge=0)
    backend: str = param("dry-run", "Output: 'dry-run' (record only), 'nidaq' (NI analog outputs) or 'serial'",
                         choices=BACKENDS)
    dry_run_log: str = param("", "dry-run: also append every write as a CSV line ix,iy,iz to this file")
    nidaq_channels: str = param("Dev1/ao0:2", "nidaq: the three analog-output channels, x, y, z in order")
    nidaq_A_per_V: list[float] = param([1.0, 1.0, 1.0], "nidaq: amplifier gain per axis in amperes per volt")
    nidaq_max_V: float = param(10.0, "nidaq: output range +- this many volts", ge=0)
    serial_port: str = param("", "serial: device (e.g. /dev/ttyUSB0) or pyserial URL of the amplifier")
    serial_baud: int = param(115200, "serial: baud rate", ge=1)
    serial_format: str = param("I {ix:.4f} {iy:.4f} {iz:.4f}\n", "serial: line sent per update (fields ix, iy, iz in A)")


class CoilDriver(Plugin):
    """Drives a three-axis Helmholtz coil with the rotating field that a command asks for.

    Model: a ``command`` (alpha_d, gamma_v) selects a field of magnitude ``field_mT`` rotating at
    ``frequency_hz``, B(t) = field_mT (cos(2 pi f t) u + sense sin(2 pi f t) v), where the unit vectors u, v of
    the rotation plane follow from alpha_d and gamma_v by ``convention``: ``"pitched"`` (ribbon swarm: the
    plane is the arena plane tilted up by gamma_v towards alpha_d), ``"rolling"`` (the plane is vertical
    through alpha_d, gamma_v tilts its axis up) or ``"helical"`` (the axis points along alpha_d, elevated by
    gamma_v); see :mod:`swarmbus_plugins.coil.field`. t is the run's clock. Each tick the field becomes per-axis
    currents I = B / ``coil_mT_per_A``, limited to ``max_current_A`` (the whole vector scaled, so the
    direction is kept) and to ``max_slew_A_s`` since the last tick (the step scaled); the output ``backend``
    gets the currents and ``coil`` is published with the field those currents really make, the currents,
    ``enabled`` and a ``reason`` (the limits that acted, or why the field is off).

    Safety (docs/safety.md has the table): the field is zero (backend zeroed at once, the slew limit does not
    apply to switching off) before the first command, when no command arrived within ``watchdog_s``, when the
    last command has ``enabled = False``, when the swarm has been reported lost for longer than
    ``lost_timeout_s``, after a command with non-finite angles, whenever the computed currents are not finite
    or exceed ``max_current_A``, while the rig's emergency stop is latched (``swarmbus estop``; commands that
    still arrive are ignored until a person clears it with ``swarmbus estop --clear``), and on ``close()``. A
    command older than ``max_command_age_s`` on arrival (Zenoh delivers what it buffered during a short link
    outage), or stamped further than that in the future, is ignored, so a returning link never replays stale
    steering. While a person holds control (``mode``, from the ``teleop`` node) only that node's commands
    count. Times are the run's clock (``node.now_ns()``), so this holds under the wall and the sim
    clock. If the process ends without ``close()`` an atexit hook and a SIGTERM handler zero the backend (the
    runtime sends SIGTERM on stop and sets PR_SET_PDEATHSIG, so a node dies with its host); nothing in
    software survives SIGKILL, so a rig should also wire its amplifier's enable or a hardware watchdog.

    Backends: ``dry-run`` (default) records the currents in memory and optionally in ``dry_run_log``;
    ``nidaq`` writes volts I / ``nidaq_A_per_V`` (within +-``nidaq_max_V``) to ``nidaq_channels`` through the
    ``nidaqmx`` package (extra ``swarmbus[nidaq]``); ``serial`` sends ``serial_format`` lines to
    ``serial_port`` at ``serial_baud`` through pyserial (extra ``swarmbus[serial]``). Ticks at 100 Hz under
    the wall clock unless the profile sets ``rate_hz``.
    """

    name = "coil"
    kind = "actuator"
    Params = CoilParams
    inputs = ("command", "swarm", "mode")
    optional_inputs = ("mode",)
    outputs = ("coil",)
    default_rate_hz = 100.0
    reactive = False

    @classmethod
    def check_config(cls, params: Any, world: Any) -> list[str]:
        """Per-axis calibrations and limits must be three finite positive numbers: a zero field per ampere
        would ask for infinite currents, a zero limit would hold the field off."""
        p: CoilParams = params
        for key in ("coil_mT_per_A", "max_current_A", "max_slew_A_s", "nidaq_A_per_V"):
            value = getattr(p, key)
            if len(value) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in value):
                raise ValueError(f"{key} must be three finite positive numbers (x, y, z), not {value}")
        for key in ("field_mT", "frequency_hz", "watchdog_s", "lost_timeout_s", "max_command_age_s", "nidaq_max_V"):
            if not math.isfinite(getattr(p, key)):
                raise ValueError(f"{key} must be a finite number, not {getattr(p, key)}; a NaN or infinite limit "
                                 f"would switch the limit off")
        return []

    def __init__(self, params: CoilParams, node: Any) -> None:
        super().__init__(params, node)
        try:
            self.check_config(params, None)
        except ValueError as exc:
            raise SwarmbusError(f"node {node.name}: params.{exc}.") from None
        self.safety = Safety(params.watchdog_s, params.lost_timeout_s)
        self.backend: Backend | None = None
        self.failsafe: Failsafe | None = None
        self.currents = np.zeros(3)
        self.command: Command | None = None
        self._last_tick_ns: int | None = None
        #: The node in control (``mode`` topic); empty: any controller's commands are obeyed.
        self.controller = ""
        #: Why the field was switched off outside the safety state machine (a bad command), until a good one.
        self._fault = ""

    def _switch_off(self) -> None:
        """Zero the currents and the output at once (switching off is never slew-limited)."""
        self.currents = np.zeros(3)
        if self.backend is not None:
            self.backend.zero()

    def start(self) -> None:
        self.backend = self._open_backend()
        self.failsafe = Failsafe(self.backend.zero)

    def _open_backend(self) -> Backend:
        p = self.params
        if p.backend == "nidaq":
            return NidaqBackend(p.nidaq_channels, p.nidaq_A_per_V, p.nidaq_max_V)
        if p.backend == "serial":
            if not p.serial_port:
                raise SwarmbusError(f"node {self.node.name}: params.serial_port is empty; backend 'serial' needs "
                                    f"the amplifier's device, e.g. /dev/ttyUSB0.")
            return SerialBackend(p.serial_port, p.serial_baud, p.serial_format)
        return DryRunBackend(p.dry_run_log)

    def on_message(self, topic: str, msg: Any) -> None:
        if topic == "mode":
            self.controller = msg.controller
            self.node.log.warning("control passes to %s", msg.controller or "the automatic controller")
            return
        if topic == "command" and self.controller and msg.source != self.controller:
            return  # a person has taken control: only their teleop node's commands count
        if topic == "command":
            cmd: Command = msg
            if not (math.isfinite(cmd.alpha_d_rad) and math.isfinite(cmd.gamma_v_rad)):
                # The runtime drops such messages at decode; a command made in-process may still hold NaN.
                self.node.log.warning("a command with non-finite angles switched the field off: alpha_d %r, "
                                      "gamma_v %r", cmd.alpha_d_rad, cmd.gamma_v_rad)
                self.command = None
                self._fault = "non-finite command"
                self._switch_off()
                return
            age_s = (self.node.now_ns() - cmd.stamp_ns) * 1e-9
            max_age = self.params.max_command_age_s
            if max_age and abs(age_s) > max_age:
                what = f"{age_s:.2f} s old" if age_s > 0 else f"stamped {-age_s:.2f} s in the future"
                self.node.log.warning("ignored a command %s (max_command_age_s %.2f s)", what, max_age)
                return
            self.command = cmd
            self._fault = ""
            self.safety.on_command(self.node.now_ns(), cmd.enabled)
        elif topic == "swarm":
            swarm: Swarm = msg
            self.safety.on_swarm(self.node.now_ns(), swarm.lost)

    def hold_currents(self, currents_A: Sequence[float]) -> list[float]:
        """Hold fixed currents for calibration (:class:`swarmbus.contract.actuation.CurrentHolder`); ones
        above ``max_current_A`` are refused, the e-stop latch is honoured."""
        wanted = np.asarray(currents_A, float)
        limit = np.asarray(self.params.max_current_A, float)
        if wanted.shape != (3,) or not np.isfinite(wanted).all() or (np.abs(wanted) > limit).any():
            raise SwarmbusError(f"node {self.node.name}: currents {list(wanted)} A are not three finite values within "
                                f"max_current_A {list(limit)}.")
        if self.safety.estop:
            raise SwarmbusError(f"node {self.node.name}: the e-stop is latched ({self.safety.estop}); clear it first.")
        assert self.backend is not None, "start() opens the backend"
        self.currents = wanted
        self.backend.write(wanted)
        return [float(v) for v in wanted]

    def on_estop(self, latched: bool, reason: str) -> None:
        """Latched: the backend is zeroed now, not at the next tick, and stays zero until a person clears it."""
        self.safety.estop = (reason or "by swarmbus estop") if latched else ""
        if latched:
            self._switch_off()
            self.node.log.error("E-STOP latched (%s): field off until cleared with `swarmbus estop --clear`", reason)
        else:
            self.node.log.warning("e-stop cleared (%s): the field follows commands again", reason)

    def on_tick(self, now_ns: int) -> None:
        if self.backend is None:
            return
        p = self.params
        dt = 0.0 if self._last_tick_ns is None else (now_ns - self._last_tick_ns) * 1e-9
        self._last_tick_ns = now_ns
        permitted, reason = self.safety.check(now_ns)
        parents = [self.command] if self.command is not None else []
        if self._fault:
            permitted, reason = False, self._fault
        if permitted and self.command is not None:
            cmd = self.command
            alpha = coil_angle(cmd.alpha_d_rad, p.camera_rotation_rad, p.camera_mirrored)
            b = field_vector(now_ns * 1e-9, alpha, cmd.gamma_v_rad, p.field_mT, p.frequency_hz, p.convention,
                             p.sense)
            target = currents_for_field(b, p.coil_mT_per_A)
            currents, limited = limit_currents(target, self.currents, dt, p.max_current_A, p.max_slew_A_s)
            # The last line of defence: whatever went wrong above, no current leaves here above its limit.
            if not np.all(np.isfinite(currents)) or np.any(np.abs(currents) > np.asarray(p.max_current_A) * (1 + 1e-9)):
                permitted, reason = False, f"fault: currents {currents.tolist()} are not finite within the limit"
                self.node.log.error("switched the field off: %s", reason)
        if not permitted or self.command is None:
            self._switch_off()
            self.node.publish("coil", Coil(stamp_ns=now_ns, field_mT=(0.0, 0.0, 0.0), currents_A=(0.0, 0.0, 0.0),
                                           enabled=False, reason=reason), parents=parents)
            return
        self.currents = currents
        self.backend.write(self.currents)
        made = self.currents * np.asarray(p.coil_mT_per_A, float)
        self.node.publish("coil", Coil(stamp_ns=now_ns, field_mT=tuple(float(v) for v in made),
                                       currents_A=tuple(float(v) for v in self.currents), enabled=True,
                                       reason=", ".join(limited)), parents=parents)

    def close(self) -> None:
        self.safety.stop()
        self.currents = np.zeros(3)
        if self.backend is not None:
            try:
                self.backend.close()
            finally:
                if self.failsafe is not None:
                    self.failsafe.disarm()
