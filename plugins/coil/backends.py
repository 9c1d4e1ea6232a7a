"""Output backends of the coil driver: where the three coil currents go.

Every backend has the same small interface: ``write(currents_A)``, ``zero()`` and ``close()`` (which zeroes
first and may be called more than once). ``dry-run`` records the currents; ``nidaq`` drives three analog
outputs of a National Instruments card that command a transconductance current amplifier; ``serial`` sends
one text line per update to a serial current amplifier. The hardware packages are imported only when such a
backend is opened, so the plugin imports and tests without them.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from swarmbus.contract.errors import SwarmbusError

BACKENDS = ("dry-run", "nidaq", "serial")


class Backend(Protocol):
    """What the coil driver needs from an output: set three currents, set them to zero, release."""

    def write(self, currents_A: np.ndarray) -> None: ...

    def zero(self) -> None: ...

    def close(self) -> None: ...


class DryRunBackend:
    """Records every write in ``records`` (the last ``max_records``) and, if ``log_path`` is set, appends
    each as a CSV line ``ix,iy,iz`` flushed at once, so the last state survives a crash of the process."""

    def __init__(self, log_path: str = "", max_records: int = 100_000) -> None:
        self.records: collections.deque[tuple[float, float, float]] = collections.deque(maxlen=max_records)
        self._log = Path(log_path).open("a", buffering=1) if log_path else None  # noqa: SIM115
        self.closed = False

    def write(self, currents_A: np.ndarray) -> None:
        rec = (float(currents_A[0]), float(currents_A[1]), float(currents_A[2]))
        self.records.append(rec)
        if self._log is not None:
            self._log.write(f"{rec[0]:.6g},{rec[1]:.6g},{rec[2]:.6g}\n")

    def zero(self) -> None:
        if not self.closed:
            self.write(np.zeros(3))

    def close(self) -> None:
        if self.closed:
            return
        self.zero()
        self.closed = True
        if self._log is not None:
            self._log.close()


def _default_nidaq_task() -> Any:
    try:
        import nidaqmx
    except ImportError:
        raise SwarmbusError("coil backend 'nidaq' needs the nidaqmx package and NI-DAQmx drivers: "
                            "pip install 'swarmbus[nidaq]'; or set backend = 'dry-run'.") from None
    return nidaqmx.Task()


class NidaqBackend:
    """Three analog-output channels (``channels``, e.g. "Dev1/ao0:2") in volts, one per coil axis, driving
    current amplifiers of ``A_per_V`` amperes per volt; outputs are written on demand, one sample per update.
    ``task_factory`` makes the ``nidaqmx.Task`` (tests pass a fake one)."""

    def __init__(self, channels: str, A_per_V: Sequence[float], max_V: float = 10.0,
                 task_factory: Callable[[], Any] | None = None) -> None:
        self.A_per_V = np.asarray(A_per_V, float)
        self.max_V = max_V
        self.task = (task_factory or _default_nidaq_task)()
        try:
            self.task.ao_channels.add_ao_voltage_chan(channels, min_val=-max_V, max_val=max_V)
        except Exception:
            self.task.close()
            raise
        self.closed = False
        self.zero()

    def volts(self, currents_A: np.ndarray) -> list[float]:
        """The output voltages for ``currents_A``, clipped to the card's range."""
        v = np.clip(np.asarray(currents_A, float) / self.A_per_V, -self.max_V, self.max_V)
        return [float(x) for x in v]

    def write(self, currents_A: np.ndarray) -> None:
        self.task.write(self.volts(currents_A), auto_start=True)

    def zero(self) -> None:
        if not self.closed:
            self.task.write([0.0, 0.0, 0.0], auto_start=True)

    def close(self) -> None:
        if self.closed:
            return
        try:
            self.zero()
            self.task.stop()
        finally:
            self.closed = True
            self.task.close()


def _default_serial_port(port: str, baud: int) -> Any:
    try:
        import serial
    except ImportError:
        raise SwarmbusError("coil backend 'serial' needs pyserial: pip install 'swarmbus[serial]'; "
                            "or set backend = 'dry-run'.") from None
    try:
        return serial.serial_for_url(port, baudrate=baud, timeout=0.1, write_timeout=0.1)
    except serial.SerialException as exc:
        raise SwarmbusError(f"coil backend 'serial': cannot open serial_port {port!r}: {exc}.") from None


class SerialBackend:
    """A serial current amplifier: each update sends ``line_format`` filled with ``ix``, ``iy``, ``iz`` (A),
    e.g. "I {ix:.4f} {iy:.4f} {iz:.4f}\\n"; zero sends it with zeros. ``port`` is a device or a pyserial URL;
    ``port_factory(port, baud)`` opens it (tests pass a fake port)."""

    def __init__(self, port: str, baud: int = 115200, line_format: str = "I {ix:.4f} {iy:.4f} {iz:.4f}\n",
                 port_factory: Callable[[str, int], Any] | None = None) -> None:
        try:
            line_format.format(ix=0.0, iy=0.0, iz=0.0)
        except (KeyError, IndexError, ValueError) as exc:
            raise SwarmbusError(f"coil params.serial_format {line_format!r} is not a format with the fields "
                                f"{{ix}}, {{iy}}, {{iz}}: {exc}.") from None
        self.line_format = line_format
        self.port = (port_factory or _default_serial_port)(port, baud)
        self.closed = False
        self.zero()

    def write(self, currents_A: np.ndarray) -> None:
        line = self.line_format.format(ix=float(currents_A[0]), iy=float(currents_A[1]), iz=float(currents_A[2]))
        self.port.write(line.encode("ascii"))
        self.port.flush()

    def zero(self) -> None:
        if not self.closed:
            self.write(np.zeros(3))

    def close(self) -> None:
        if self.closed:
            return
        try:
            self.zero()
        finally:
            self.closed = True
            self.port.close()
