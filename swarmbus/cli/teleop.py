"""``swarmbus teleop [PROFILE]``: steer the swarm by hand from a terminal (and a gamepad, if one is present).

It joins the rig's bus as a client and sends the person's input on ``manual`` ten times a second; the
profile's `teleop` node turns it into commands and takes control of the actuators while the person holds it
(``m``), and hands it back to the automatic controller on ``m`` again or on quitting. No restart is needed
either way. Keys: left/right (or a/d) turn the direction by 15 deg, up/down (or w/s) the pitch by 5 deg,
space switches the field on and off, x switches it off, m takes or hands back control, q quits.
"""

from __future__ import annotations

import math
import os
import select
import sys
import termios
import time
import tty
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from swarmbus.cli.client import open_tool_session
from swarmbus.config.profile import load_profile
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Manual, encode
from swarmbus.runtime.bus import data_key
from swarmbus.runtime.estop import person

PERIOD_S = 0.1
KEYS = {"\x1b[D": "left", "\x1b[C": "right", "\x1b[A": "up", "\x1b[B": "down", "a": "left", "d": "right",
        "w": "up", "s": "down", " ": "field", "x": "off", "m": "manual", "q": "quit"}


@dataclass
class Steering:
    """What the person asks for: direction and pitch (deg), field on, in control."""

    alpha_deg: float = 0.0
    gamma_deg: float = 20.0
    drive: bool = False
    active: bool = False

    def press(self, key: str) -> bool:
        """Apply one key; False when the person quits."""
        if key in ("left", "right"):
            self.alpha_deg = (self.alpha_deg + (15.0 if key == "left" else -15.0)) % 360.0
        elif key in ("up", "down"):
            self.gamma_deg = min(90.0, max(0.0, self.gamma_deg + (5.0 if key == "up" else -5.0)))
        elif key == "field":
            self.drive = not self.drive
        elif key == "off":
            self.drive = False
        elif key == "manual":
            self.active = not self.active
            self.drive = False  # taking or handing back control never starts the field by itself
        return key != "quit"

    def line(self) -> str:
        who = "MANUAL" if self.active else "auto  "
        field = "field ON " if self.drive and self.active else "field off"
        return (f"\r{who} | {field} | direction {self.alpha_deg:5.1f} deg | pitch {self.gamma_deg:4.1f} deg | "
                f"arrows: direction/pitch, space: field, m: manual/auto, q: quit ")


def stick_steering(x: float, y: float, dead_zone: float = 0.3) -> tuple[float, bool, float]:
    """A gamepad stick (x right, y down, each in [-1, 1]) as (direction deg, field on, share of the pitch)."""
    magnitude = min(1.0, math.hypot(x, y))
    if magnitude < dead_zone:
        return 0.0, False, 0.0
    return math.degrees(math.atan2(-y, x)) % 360.0, True, magnitude


def split_keys(data: str) -> list[str]:
    """The keys in what the terminal delivered (arrow keys are three-character escape sequences)."""
    out, i = [], 0
    while i < len(data):
        seq = data[i:i + 3] if data[i] == "\x1b" else data[i]
        out.append(KEYS.get(seq, ""))
        i += len(seq)
    return [k for k in out if k]


def _gamepad() -> Any:
    """The first gamepad through pygame, or None (no pygame, or no gamepad plugged in)."""
    try:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        import pygame
    except ImportError:
        return None
    pygame.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:
        return None
    pad = pygame.joystick.Joystick(0)
    pad.init()
    return pad


def teleop(profile: Path = typer.Argument(None, help="The rig's profile (its rig name, this host's hub)."),
           host: str = typer.Option(None, "--host", help="This machine's host in the profile (its hub and certificates)."),
           connect: str = typer.Option(None, "--connect", help="Hub endpoint to use (default: this machine's hub)."),
           rig: str = typer.Option(None, "--rig", help="The rig (default: the profile's rig, else 'default').")) -> None:
    """Steer the swarm by hand (keyboard, or a gamepad if present) through the profile's teleop node."""
    if not sys.stdin.isatty():
        raise SwarmbusError("swarmbus teleop reads the keyboard and needs a terminal; run it in one (not in a pipe).")
    prof = load_profile(profile) if profile is not None else None
    if prof is not None and not any(n.plugin == "teleop" for n in prof.nodes.values()):
        raise SwarmbusError(f"{prof.path}: no node runs the teleop plugin, so nothing would act on the keys; add "
                            f"[nodes.teleop] plugin = \"teleop\" (see docs/rig.md).")
    rig_name = rig or (prof.rig if prof is not None else "default")
    session, _ = open_tool_session(prof, host, connect, "teleop",
                                   "start `swarmbus up` first, or name a hub with --connect.")
    steer, pad, seq, by = Steering(), _gamepad(), 0, person()
    old = termios.tcgetattr(sys.stdin)
    with session:
        publisher = session.declare_publisher(data_key(rig_name, "manual"))
        try:
            tty.setcbreak(sys.stdin.fileno())
            running = True
            while running:
                ready, _, _ = select.select([sys.stdin], [], [], PERIOD_S)
                if ready:
                    for key in split_keys(os.read(sys.stdin.fileno(), 64).decode(errors="ignore")):
                        running = steer.press(key) and running
                if pad is not None:
                    import pygame

                    pygame.event.pump()
                    alpha, drive, share = stick_steering(pad.get_axis(0), pad.get_axis(1))
                    if drive:
                        steer.alpha_deg, steer.drive = alpha, steer.active
                        steer.gamma_deg = 90.0 * share * 0.5
                seq += 1
                msg = Manual(stamp_ns=time.time_ns(), source="teleop-cli", seq=seq, by=by,
                             alpha_d_rad=math.radians(steer.alpha_deg), gamma_v_rad=math.radians(steer.gamma_deg),
                             drive=steer.drive and steer.active, active=steer.active and running)
                publisher.put(encode(msg), attachment=f"teleop-cli:{seq}".encode())
                sys.stdout.write(steer.line())
                sys.stdout.flush()
        finally:
            termios.tcsetattr(sys.stdin, termios.TCSADRAIN, old)
            publisher.put(encode(Manual(stamp_ns=time.time_ns(), source="teleop-cli", seq=seq + 1, by=by)),
                          attachment=f"teleop-cli:{seq + 1}".encode())  # hand control back, field off
            publisher.undeclare()
    sys.stdout.write("\ncontrol handed back to the automatic controller\n")


def register(app: typer.Typer) -> None:
    app.command()(teleop)
