"""A Zenoh client of a running rig's hub that keeps what it hears on some topics, for tests that follow a run."""

from __future__ import annotations

import json
import time
from typing import Any

from swarmbus.config.zenoh import client_settings
from swarmbus.contract.errors import SwarmbusError
from swarmbus.runtime.bus import open_session


class Watch:
    """Subscribes ``swarmbus/RIG/TOPIC`` for each topic on the hub at ``port``; ``seen[topic]`` holds the JSON."""

    def __init__(self, port: int, rig: str, topics: tuple[str, ...], timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.session = open_session(client_settings(f"tcp/127.0.0.1:{port}"))
                break
            except SwarmbusError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.seen: dict[str, list[dict[str, Any]]] = {t: [] for t in topics}
        self._subs = [self.session.declare_subscriber(f"swarmbus/{rig}/{t}", self._keep) for t in topics]

    def _keep(self, sample: Any) -> None:
        self.seen[str(sample.key_expr).rsplit("/", 1)[-1]].append(json.loads(sample.payload.to_bytes()))

    def wait_for(self, topic: str, test: Any, timeout_s: float) -> bool:
        """Whether a message on ``topic`` for which ``test(msg)`` holds arrives within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(test(m) for m in list(self.seen[topic])):
                return True
            time.sleep(0.05)
        return False

    def clear(self) -> None:
        for kept in self.seen.values():
            kept.clear()

    def close(self) -> None:
        self.session.close()
