"""The base class of every node plugin and the node context a plugin talks to.

A plugin is a class with a ``name``, a ``kind``, a ``Params`` dataclass and the topics it reads and writes.
The host builds one instance per node; the node runtime calls :meth:`Plugin.on_message` for each input
message and :meth:`Plugin.on_tick` at the node's rate, under either clock. A plugin never touches Zenoh.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any, ClassVar, Protocol

from swarmbus.contract.params import NoParams, param

__all__ = ["KINDS", "Node", "NoParams", "Plugin", "param"]

KINDS = ("actuator", "camera", "detector", "planner", "selector", "controller", "recorder", "tool")


class Node(Protocol):
    """What the runtime offers a plugin instance: publishing, time, the world, a seed and a logger."""

    name: str
    rig: str
    seed: int
    log: logging.Logger

    def publish(self, topic: str, msg: Any, parents: Sequence[Any] = ()) -> None:
        """Publish ``msg`` on ``topic``; ``parents`` are the input messages it was computed from."""

    def now_ns(self) -> int:
        """The current time of the run's clock (simulated under ``sim``, wall under ``wall``)."""

    @property
    def world(self) -> Any:
        """The profile's world (:class:`swarmbus.config.world.World`); loaded on first use."""

    def request_stop(self, reason: str) -> None:
        """Ask the host to end the run (for instance when every target is tracked)."""


class Plugin:
    """Base class of node plugins.

    Subclasses set the class attributes and override the callbacks they need. ``inputs`` and ``outputs``
    are topic names (``swarm``, ``path``, ...); the node subscribes to every input topic.
    """

    name: ClassVar[str]
    kind: ClassVar[str]
    Params: ClassVar[type] = NoParams
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[str, ...]] = ()
    #: Default rate of on_tick in Hz; 0 means the node only reacts to messages.
    default_rate_hz: ClassVar[float] = 0.0
    #: False when on_message never publishes: under the sim clock its inputs then wait for its next tick
    #: instead of costing a round of their own.
    reactive: ClassVar[bool] = True
    #: True for nodes that take every data topic of the rig as raw JSON bytes (recorders, bridges).
    wants_raw: ClassVar[bool] = False
    #: Inputs the plugin works without (``swarmbus check`` says nothing when no node publishes them).
    optional_inputs: ClassVar[tuple[str, ...]] = ()
    #: Outputs it publishes only while it holds control on ``mode`` (a person's override), so another
    #: publisher of them is expected and not warned about.
    override_outputs: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def check_config(cls, params: Any, world: Any) -> list[str]:
        """Check a node's built ``params`` against the profile's ``world`` (None without one) before anything
        runs: ``swarmbus check`` and ``swarmbus up`` call it. Raise ``SwarmbusError`` (or ``ValueError``) with
        what :meth:`start` would refuse, so the run is refused up front; return warnings (one sentence each)
        for what start() would silently change. The default checks nothing."""
        return []

    def __init__(self, params: Any, node: Node) -> None:
        self.params = params
        self.node = node

    def start(self) -> None:
        """Called once after the bus is up and before the first message or tick; open hardware here."""

    def on_message(self, topic: str, msg: Any) -> None:
        """Called for each message on an input topic, in a deterministic order under the sim clock."""

    def on_tick(self, now_ns: int) -> None:
        """Called at the node's rate with the clock's time in nanoseconds."""

    def on_estop(self, latched: bool, reason: str) -> None:
        """Called when a person latches the rig's emergency stop (``swarmbus estop``) or clears it, and at start
        while it is latched. An actuator must switch its output off at once and keep it off while latched,
        whatever commands still arrive; other nodes may ignore it."""

    def on_raw(self, topic: str, payload: bytes, receipt_ns: int) -> None:
        """Called for every data message of the rig when ``wants_raw`` is set, undecoded."""

    def close(self) -> None:
        """Called once when the node stops, also after a crash of another node; release hardware here."""
