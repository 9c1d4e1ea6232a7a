"""What an actuator plugin may offer beyond its node: holding fixed coil currents, which `swarmbus calibrate
coil --guided` steps through while a person reads a gaussmeter."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable


@runtime_checkable
class CurrentHolder(Protocol):
    """An actuator that can hold per-axis currents (A) outside any run, after ``start()``.

    ``hold_currents`` applies the currents within the actuator's own limits (refusing ones above them with a
    SwarmbusError) and returns what it applied; ``close()`` switches them off.
    """

    def hold_currents(self, currents_A: Sequence[float]) -> list[float]: ...
