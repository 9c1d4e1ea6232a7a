"""The ``foxglove`` tool: a live view of a running rig over the Foxglove WebSocket protocol.

It takes every data topic of the rig as raw JSON (as the recorder does) and serves each on a channel with
the same topic, schema name and JSON Schema as the recording, through foxglove-sdk's WebSocket server, so
Foxglove (or Lichtblick) opens the running rig exactly as it opens its recording: "Open connection",
"Foxglove WebSocket", ``ws://127.0.0.1:8765``. The server listens on loopback unless ``host`` says otherwise;
docs/foxglove.md says how to reach it from another machine. Messages are served with the recording's
log_time: the wall time of receipt under the wall clock, and under the sim clock the run's start plus the
message's stamp, so a live sim run plays on the same timeline as its recording.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

from swarmbus.config.registry import registry
from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.messages import json_schema
from swarmbus.contract.plugin import Plugin, param


@dataclass
class FoxgloveParams:
    host: str = param("127.0.0.1", "Address the WebSocket server listens on. Loopback by default, so the view is "
                                   "off the lab network; reach it from another machine through an SSH tunnel, "
                                   "or set the PC's lab address (docs/foxglove.md).")
    port: int = param(8765, "TCP port of the WebSocket server (Foxglove's default); 0 picks a free one, logged.",
                      ge=0, le=65535)
    topics: list[str] = param([], "Topics to serve; empty serves every data topic of the rig.")
    server_name: str = param("", "Name Foxglove shows for the connection; empty is 'swarmbus <rig>'.")


class FoxgloveLive(Plugin):
    """Serves every data topic of the rig live over the Foxglove WebSocket protocol, with the recording's schemas."""

    name = "foxglove"
    kind = "tool"
    Params = FoxgloveParams
    wants_raw = True

    def start(self) -> None:
        import foxglove

        self._foxglove = foxglove
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name=self.params.server_name or f"swarmbus {self.node.rig}",
                                                host=self.params.host, port=self.params.port,
                                                context=self.context)
        except Exception as exc:  # the SDK raises its own error type for a port in use or a bad address
            raise SwarmbusError(f"node {self.node.name}: the Foxglove WebSocket server cannot listen on "
                                f"{self.params.host}:{self.params.port} ({exc}); set params.port to a free port "
                                f"(0 picks one) or params.host to an address of this machine.") from None
        self.port = self.server.port
        self.node.log.info("Foxglove live view on ws://%s:%d (Foxglove: Open connection > Foxglove WebSocket)",
                           self.params.host, self.port)
        self.schemas = registry().topic_schemas()
        self.channels: dict[str, Any] = {}
        self.wanted = set(self.params.topics)
        sim = getattr(self.node, "clock_mode", "wall") == "sim"
        self.sim_epoch_ns = time.time_ns() if sim else None

    def _channel(self, topic: str) -> Any:
        channel = self.channels.get(topic)
        if channel is None:
            name, text = self.schemas.get(topic, (f"swarmbus.{topic}", json.dumps(json_schema(None))))
            schema = self._foxglove.Schema(name=name, encoding="jsonschema", data=text.encode())
            channel = self._foxglove.Channel(topic, schema=schema, message_encoding="json", context=self.context)
            self.channels[topic] = channel
        return channel

    def on_raw(self, topic: str, payload: bytes, receipt_ns: int) -> None:
        if self.wanted and topic not in self.wanted:
            return
        log_time = receipt_ns or time.time_ns()
        if self.sim_epoch_ns is not None:
            log_time = self.sim_epoch_ns + _stamp_ns(payload, 0)
        self._channel(topic).log(payload, log_time=log_time)

    def close(self) -> None:
        server = getattr(self, "server", None)
        if server is not None:
            server.stop()


def _stamp_ns(payload: bytes, default: int) -> int:
    """The message's ``stamp_ns``, which the encoder writes first; the rest of a large frame is not parsed."""
    head = payload[:40]
    if head.startswith(b'{"stamp_ns":'):
        digits = head[12:].split(b",", 1)[0].split(b"}", 1)[0]
        if digits.isdigit():
            return int(digits)
    try:
        return int(json.loads(payload).get("stamp_ns", default))
    except (ValueError, AttributeError):
        return default


@hookimpl
def register_plugins(register):  # type: ignore[no-untyped-def]
    register(FoxgloveLive)
