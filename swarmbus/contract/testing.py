"""A bus-free node context for unit-testing a plugin's node wrapper: it keeps what the plugin publishes.

Integration tests run plugins over the real bus with ``swarmbus up``; this harness is for the thin wrapper
logic alone (message in, message out) so that a plugin's tests need no Zenoh session.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from swarmbus.contract.messages import fill_header
from swarmbus.contract.params import build_params
from swarmbus.contract.plugin import Plugin


class LocalNode:
    """Implements :class:`swarmbus.contract.plugin.Node` in memory; ``published`` holds ``(topic, msg)`` pairs."""

    def __init__(self, name: str = "node", world: Any = None, seed: int = 0, rig: str = "test") -> None:
        self.name = name
        self.rig = rig
        self.seed = seed
        self.log = logging.getLogger(f"swarmbus.{name}")
        self._world = world
        self.time_ns = 0
        self.published: list[tuple[str, Any]] = []
        self.stop_reason: str | None = None
        self._seq = 0

    @property
    def world(self) -> Any:
        return self._world

    def now_ns(self) -> int:
        return self.time_ns

    def publish(self, topic: str, msg: Any, parents: Sequence[Any] = ()) -> None:
        self._seq += 1
        fill_header(msg, self.name, self._seq, parents)
        self.published.append((topic, msg))

    def request_stop(self, reason: str) -> None:
        self.stop_reason = reason

    def last(self, topic: str) -> Any:
        """The last message published on ``topic``."""
        return next(m for t, m in reversed(self.published) if t == topic)


def make_plugin(cls: type[Plugin], params: dict[str, Any] | None = None, **node_kwargs: Any) -> tuple[Plugin, LocalNode]:
    """Instantiate a plugin with validated params on a :class:`LocalNode`, and call its ``start``."""
    node = LocalNode(name=node_kwargs.pop("name", cls.name), **node_kwargs)
    plugin = cls(build_params(cls, params or {}, where=f"{cls.name}.params"), node)
    plugin.start()
    return plugin, node
