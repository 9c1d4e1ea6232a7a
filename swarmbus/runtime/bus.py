"""The bus: plain Zenoh sessions configured from the profile, and the key layout ``swarmbus/<rig>/<topic>``.

Each host runs one hub session (a Zenoh router by default, its settings from :mod:`swarmbus.config.zenoh`)
and every node process a client session that connects to its host's hub over loopback. Control traffic
(clock ticks, readiness, stop) lives under the verbatim chunk ``@sys`` so that ``swarmbus/<rig>/**`` sees data
only.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Callable
from typing import Any

import zenoh

from swarmbus.contract.errors import SwarmbusError

SYS = "@sys"


def data_key(rig: str, topic: str) -> str:
    """The Zenoh key of a data topic."""
    return f"swarmbus/{rig}/{topic}"


def sys_key(rig: str, *parts: str) -> str:
    """The Zenoh key of a control message; ``**`` on the rig does not match it."""
    return "/".join(("swarmbus", rig, SYS, *parts))


def make_config(settings: dict[str, Any], where: str = "[zenoh]") -> zenoh.Config:
    """A Zenoh config from nested settings; each leaf is inserted at its path, so every Zenoh key is reachable."""
    conf = zenoh.Config()
    _insert(conf, settings, "", where)
    return conf


def _insert(conf: zenoh.Config, table: dict[str, Any], prefix: str, where: str) -> None:
    for key, value in table.items():
        path = f"{prefix}/{key}" if prefix else key
        if isinstance(value, dict):
            try:
                _insert(conf, value, path, where)
                continue
            except SwarmbusError as leaf_error:
                # An optional table that Zenoh leaves unset (e.g. connect.retry) takes only a whole object.
                try:
                    conf.insert_json5(path, json.dumps(value))
                except Exception:
                    raise leaf_error from None
                continue
        try:
            conf.insert_json5(path, json.dumps(value))
        except Exception as exc:
            raise SwarmbusError(f"{where}: Zenoh rejected the setting '{path.replace('/', '.')}' = {value!r}: "
                                f"{exc}. See the Zenoh configuration reference for allowed keys.") from None


def free_port() -> int:
    """A TCP port on loopback that is free right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def check_port_free(endpoint: str, where: str) -> None:
    """Refuse to start when a tcp/udp loopback endpoint's port is already taken, naming the endpoint."""
    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if proto not in ("tcp", "udp", "tls", "quic") or not port.isdigit() or int(port) == 0:
        return
    host = host.strip("[]")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    kind = socket.SOCK_DGRAM if proto in ("udp", "quic") else socket.SOCK_STREAM
    with socket.socket(family, kind) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as Zenoh does: TIME_WAIT is no conflict
        try:
            s.bind((host, int(port)))
        except OSError as exc:
            raise SwarmbusError(f"{where}: cannot listen on {endpoint}: {exc.strerror}. Another swarmbus host or "
                                f"Zenoh router is probably running there; stop it, or set another port in "
                                f"[zenoh] listen.endpoints.") from None


def open_session(settings: dict[str, Any], where: str = "[zenoh]") -> zenoh.Session:
    """Open a Zenoh session, turning Zenoh's failure into a one-paragraph error."""
    try:
        return zenoh.open(make_config(settings, where))
    except SwarmbusError:
        raise
    except Exception as exc:
        raise SwarmbusError(f"{where}: Zenoh could not open a session: {exc}.") from None


class Bus:
    """A session bound to one rig: typed-agnostic publish and subscribe of raw JSON payloads."""

    def __init__(self, session: zenoh.Session, rig: str) -> None:
        self.session = session
        self.rig = rig
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subscribers: list[zenoh.Subscriber] = []

    def declare(self, key: str) -> zenoh.Publisher:
        """The publisher of ``key`` (reliable, blocking, express), declared on first use.

        Nodes declare every output before they say ready, so the router knows the publisher and its
        subscribers long before the first message, also on a loaded machine.
        """
        pub = self._publishers.get(key)
        if pub is None:
            pub = self.session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                                 reliability=zenoh.Reliability.RELIABLE, express=True)
            self._publishers[key] = pub
        return pub

    def put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        self.declare(key).put(payload, attachment=attachment)

    def subscribe(self, key: str, callback: Callable[[zenoh.Sample], None]) -> zenoh.Subscriber:
        sub = self.session.declare_subscriber(key, callback)
        self._subscribers.append(sub)
        return sub

    def close(self) -> None:
        for sub in self._subscribers:
            sub.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        self._subscribers.clear()
        self._publishers.clear()
