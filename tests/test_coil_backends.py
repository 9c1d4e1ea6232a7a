"""Coil output backends, each driven against a fake device at the driver boundary only."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest
from swarmbus_plugins.coil.backends import NidaqBackend, SerialBackend
from swarmbus_plugins.coil.driver import CoilDriver

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import Command
from swarmbus.contract.testing import make_plugin


class FakeAOChannels:
    def __init__(self, task: FakeTask) -> None:
        self.task = task

    def add_ao_voltage_chan(self, physical_channel: str, min_val: float, max_val: float) -> None:
        self.task.channels.append((physical_channel, min_val, max_val))


class FakeTask:
    """Stands in for nidaqmx.Task: records the channels and every on-demand write."""

    instances: list[FakeTask] = []

    def __init__(self) -> None:
        self.channels: list[tuple[str, float, float]] = []
        self.ao_channels = FakeAOChannels(self)
        self.writes: list[list[float]] = []
        self.stopped = self.closed = False
        FakeTask.instances.append(self)

    def write(self, data: list[float], auto_start: bool = False) -> int:
        assert auto_start and not self.closed and len(data) == 3
        self.writes.append(list(data))
        return 1

    def stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        self.closed = True


def test_nidaq_backend_writes_volts_per_amplifier_gain_and_zeroes_on_close() -> None:
    task = FakeTask()
    b = NidaqBackend("Dev2/ao0:2", [2.0, 2.0, 4.0], max_V=5.0, task_factory=lambda: task)
    assert task.channels == [("Dev2/ao0:2", -5.0, 5.0)]
    assert task.writes == [[0.0, 0.0, 0.0]]  # opening starts from zero
    b.write(np.array([4.0, -2.0, 40.0]))
    assert task.writes[-1] == [2.0, -1.0, 5.0]  # volts = A / (A/V), clipped to the card's range
    b.close()
    assert task.writes[-1] == [0.0, 0.0, 0.0] and task.stopped and task.closed
    b.close()  # idempotent
    assert len(task.writes) == 3


def test_coil_plugin_selects_nidaq_through_the_nidaqmx_package(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = types.ModuleType("nidaqmx")
    fake.Task = FakeTask  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "nidaqmx", fake)
    FakeTask.instances.clear()
    plugin, node = make_plugin(CoilDriver, {"backend": "nidaq", "nidaq_A_per_V": [0.5, 0.5, 0.5]})
    task = FakeTask.instances[-1]
    node.time_ns = 10_000_000
    plugin.on_message("command", Command(stamp_ns=node.time_ns, alpha_d_rad=0.0, gamma_v_rad=0.0))
    plugin.on_tick(node.time_ns)
    coil = node.last("coil")
    np.testing.assert_allclose(task.writes[-1], np.array(coil.currents_A) / 0.5)
    plugin.close()
    assert task.writes[-1] == [0.0, 0.0, 0.0] and task.closed


def test_nidaq_without_the_package_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "nidaqmx", None)  # import fails as if not installed
    with pytest.raises(SwarmbusError, match=r"swarmbus\[nidaq\]"):
        make_plugin(CoilDriver, {"backend": "nidaq"})


class FakePort:
    """Stands in for a pyserial port: keeps the bytes written."""

    def __init__(self) -> None:
        self.data = b""
        self.closed = False

    def write(self, data: bytes) -> int:
        assert not self.closed
        self.data += data
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def test_serial_backend_sends_one_formatted_line_per_update() -> None:
    port = FakePort()
    opened: list[tuple[str, int]] = []

    def factory(name: str, baud: int) -> FakePort:
        opened.append((name, baud))
        return port

    b = SerialBackend("/dev/ttyUSB7", 57600, "SET {ix:.2f},{iy:.2f},{iz:.2f}\r\n", port_factory=factory)
    b.write(np.array([1.0, -2.5, 0.125]))
    b.close()
    assert opened == [("/dev/ttyUSB7", 57600)]
    assert port.data.decode().split("\r\n")[:3] == ["SET 0.00,0.00,0.00", "SET 1.00,-2.50,0.12", "SET 0.00,0.00,0.00"]
    assert port.closed


def test_serial_format_is_checked() -> None:
    with pytest.raises(SwarmbusError, match="serial_format"):
        SerialBackend("x", 9600, "I {current}\n", port_factory=lambda n, b: FakePort())


def test_serial_backend_over_a_pyserial_loopback_port() -> None:
    serial = pytest.importorskip("serial")
    port = serial.serial_for_url("loop://", timeout=0.5)
    b = SerialBackend("loop://", line_format="I {ix:.3f} {iy:.3f} {iz:.3f}\n", port_factory=lambda n, baud: port)
    b.write(np.array([0.5, 0.25, -1.0]))
    assert port.readline() == b"I 0.000 0.000 0.000\n"
    assert port.readline() == b"I 0.500 0.250 -1.000\n"
    b.zero()
    assert port.readline() == b"I 0.000 0.000 0.000\n"
    b.close()
