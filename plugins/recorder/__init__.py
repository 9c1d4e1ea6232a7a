"""The ``mcap`` recorder: every data topic of the rig into one MCAP file."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from swarmbus.contract.hookspecs import hookimpl
from swarmbus.contract.plugin import Plugin, param
from swarmbus.record.mcap_file import COMPRESSIONS, McapRecorder


@dataclass
class McapParams:
    path: str = param("run.mcap", "File to write; its folder is created.")
    chunk_size: int = param(256 * 1024, "Bytes per MCAP chunk; a recorder killed outright loses at most one.",
                            ge=1024)
    compression: str = param("zstd", "Chunk compression.", choices=tuple(COMPRESSIONS))
    metadata: dict[str, Any] = param({}, "MCAP metadata records {name: {key: value}}; the host fills it.")
    schemas: dict[str, list[str]] = param({}, "{topic: [schema name, JSON Schema]} beyond the builtin topics; "
                                              "the host fills it.")
    continue_run: bool = param(False, "Continue the recording already at path (the host sets it when it restarts "
                                      "a crashed recorder): what the file holds is copied in first.")


class McapRecorderPlugin(Plugin):
    """Records every data topic of the rig to MCAP with each topic's JSON Schema and the run's metadata.

    Under the wall clock publish_time is the message's ``stamp_ns`` and log_time the wall time of receipt.
    Under the sim clock log_time is the run's wall start plus ``stamp_ns`` (a viewer plays the run at the
    simulated rate, on the day it ran) and publish_time the wall time of receipt.
    """

    name = "mcap"
    kind = "recorder"
    Params = McapParams
    wants_raw = True

    def start(self) -> None:
        metadata = {name: {k: v if isinstance(v, str) else json.dumps(v) for k, v in table.items()}
                    for name, table in self.params.metadata.items()}
        schemas = {t: (v[0], v[1]) for t, v in self.params.schemas.items()}
        self.recorder = McapRecorder(self.params.path, metadata, self.params.chunk_size, self.params.compression,
                                     schemas=schemas, continue_run=self.params.continue_run,
                                     sim_epoch_ns=sim_epoch_ns(self.params.metadata))
        if self.recorder.continued is not None:
            self.node.log.warning("continued the recording %s after a restart: %d message(s) kept; lost: %s",
                                  self.params.path, self.recorder.continued.messages,
                                  self.recorder.continued.describe())

    def on_raw(self, topic: str, payload: bytes, receipt_ns: int) -> None:
        self.recorder.write(topic, payload, receipt_ns or time.time_ns())

    def close(self) -> None:
        self.recorder.finish()


def sim_epoch_ns(metadata: dict[str, Any]) -> int | None:
    """Where simulated time 0 lies on the wall clock: the run's start (``run.started``) under the sim clock.

    None under the wall clock. The start comes from the run's metadata rather than this process's clock, so
    a recorder restarted mid-run keeps the same timeline.
    """
    run = metadata.get("run", {})
    if run.get("clock") != "sim":
        return None
    try:
        return int(datetime.fromisoformat(str(run["started"])).timestamp() * 1e6) * 1000
    except (KeyError, ValueError):
        return time.time_ns()


@hookimpl
def register_plugins(register):  # type: ignore[no-untyped-def]
    register(McapRecorderPlugin)
