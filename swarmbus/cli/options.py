"""Checks of the command line's numbers, shared by every verb: ports in 1-65535, and floats that must be
finite and within bounds (``--duration nan`` would run for ever, ``--duration -5`` run nothing). A bad value
is a usage error: one paragraph naming the option and what is allowed, exit code 2."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import typer

#: The range of a TCP or UDP port a hub can listen on.
PORT_MIN, PORT_MAX = 1, 65535


def bounds_text(gt: float | None = None, ge: float | None = None, le: float | None = None) -> str:
    """``"> 0 and <= 10"`` for the given bounds."""
    parts = [f"> {gt:g}" if gt is not None else "", f">= {ge:g}" if ge is not None else "",
             f"<= {le:g}" if le is not None else ""]
    return " and ".join(p for p in parts if p)


def check_float(value: float, what: str, gt: float | None = None, ge: float | None = None,
                le: float | None = None) -> str:
    """Why ``value`` is not a finite number within the bounds, or "" when it is (NaN fails every bound)."""
    ok = math.isfinite(value) and (gt is None or value > gt) and (ge is None or value >= ge) \
        and (le is None or value <= le)
    if ok:
        return ""
    bounds = bounds_text(gt, ge, le)
    return f"{value!r} is not allowed: {what} must be a finite number{' ' + bounds if bounds else ''}."


def finite(what: str, gt: float | None = None, ge: float | None = None,
           le: float | None = None) -> Callable[[Any], Any]:
    """A typer callback that refuses NaN, infinity and values outside the bounds (None passes: not given)."""

    def callback(value: Any) -> Any:
        values = value if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if v is not None and (problem := check_float(float(v), what, gt, ge, le)):
                raise typer.BadParameter(problem)
        return value

    return callback


def port_option(help_text: str) -> Any:
    """The ``--port`` option of a hub: a whole number from 1 to 65535, or not given (the profile's port)."""
    return typer.Option(None, "--port", min=PORT_MIN, max=PORT_MAX, help=help_text)
