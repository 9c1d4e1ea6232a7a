"""Recording runs to MCAP and reading them back, truncated files included.

Each topic becomes a channel with the JSON Schema of its message type (Foxglove's schema name where one
fits). Under the wall clock publish_time is the message's ``stamp_ns`` and log_time the wall time of receipt;
under the sim clock log_time is the simulated time on the run's real date (wall start plus ``stamp_ns``), so
viewers play at the simulated rate, and publish_time keeps the wall time of receipt. The run's resolved
profile, plugin versions, seeds and git revision are written as metadata first, so even a truncated file
explains itself. Completed chunks go straight to the file, so a recorder killed outright loses at most the
chunk it was filling.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from swarmbus.contract.errors import SwarmbusError
from swarmbus.contract.messages import TOPICS, json_schema, schema_name

#: The metadata record that says a recording's log_time is simulated time (written under the sim clock).
TIME_BASE_RECORD = "time_base"
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class McapRecorder:
    """Writes bus messages to an MCAP file, one channel per topic."""

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None,
                 chunk_size: int = 256 * 1024, compression: str = "zstd",
                 schemas: dict[str, tuple[str, str]] | None = None, chunk_seconds: float = 1.0,
                 sim_epoch_ns: int | None = None) -> None:
        self.path = Path(path)
        #: Under the sim clock, the wall time at which simulated time 0 is placed (log_time = this + stamp_ns).
        self.sim_epoch_ns = sim_epoch_ns
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        self._writer.start(profile="", library="swarmbus")
        self._schemas = {t: (schema_name(tp, t), json.dumps(json_schema(tp))) for t, tp in TOPICS.items()}
        self._schemas.update({t: (name, text) for t, (name, text) in (schemas or {}).items()})
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, data)
        if sim_epoch_ns is not None:
            self._writer.add_metadata(TIME_BASE_RECORD, {"log_time": "sim", "sim_epoch_ns": str(sim_epoch_ns),
                                                         "publish_time": "wall time of receipt"})
        self._finished = False
        self._chunk_started = time.monotonic()
        self.chunk_seconds = chunk_seconds

    def _channel(self, topic: str) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            name, text = self._schemas.get(topic, (f"swarmbus.{topic}", json.dumps(json_schema(None))))
            schema = self._writer.register_schema(name, "jsonschema", text.encode())
            channel = self._writer.register_channel(topic, "json", schema)
            self._channels[topic] = channel
        return channel

    def write(self, topic: str, data: bytes, log_time_ns: int, stamp_ns: int | None = None) -> None:
        """Add one message received at wall time ``log_time_ns``; ``stamp_ns`` is read from the JSON when not given."""
        if stamp_ns is None:
            stamp_ns = _stamp_of(data, log_time_ns)
        log_time, publish_time = log_time_ns, stamp_ns
        if self.sim_epoch_ns is not None:
            log_time, publish_time = self.sim_epoch_ns + stamp_ns, log_time_ns
        seq = self.counts.get(topic, 0)
        self._writer.add_message(self._channel(topic), log_time=log_time, data=data, publish_time=publish_time,
                                 sequence=seq)
        self.counts[topic] = seq + 1
        if time.monotonic() - self._chunk_started > self.chunk_seconds:
            # A slow topic must not sit in an unwritten chunk for minutes: close the chunk on time too.
            # mcap's Writer has no public call for this; its chunk finaliser is name-mangled.
            finalize = getattr(self._writer, "_Writer__finalize_chunk", None)
            if finalize is not None:
                finalize()
            self._file.flush()  # chunks larger than the file buffer reach the OS at once anyway
            self._chunk_started = time.monotonic()

    def finish(self) -> None:
        """Write the summary and close the file; safe to call twice."""
        if not self._finished:
            self._finished = True
            self._writer.finish()
            self._file.close()


def _stamp_of(data: bytes, default: int) -> int:
    # The header's stamp_ns is the first key that the encoder writes; avoid parsing large frames in full.
    head = data[:64]
    if head.startswith(b'{"stamp_ns":'):
        digits = head[12:].split(b",", 1)[0].split(b"}", 1)[0]
        if digits.isdigit():
            return int(digits)
    try:
        return int(json.loads(data).get("stamp_ns", default))
    except (ValueError, AttributeError):
        return default


@dataclass
class RecordedMessage:
    """One message read back: its topic, stamp, log time, decoded JSON and the wall time of its receipt."""

    topic: str
    stamp_ns: int
    log_time_ns: int
    data: dict[str, Any]
    #: Wall time at which the recorder received it (log_time under the wall clock, publish_time under sim).
    receipt_ns: int = 0


@dataclass
class Recording:
    """Everything read from an MCAP file; ``truncated`` says whether it ended before its footer."""

    path: Path
    messages: list[RecordedMessage]
    metadata: dict[str, dict[str, str]]
    schemas: dict[str, str]
    truncated: bool

    def topic(self, name: str) -> list[RecordedMessage]:
        return [m for m in self.messages if m.topic == name]

    @property
    def topics(self) -> set[str]:
        return {m.topic for m in self.messages}


def iter_records(path: Path) -> Iterator[Any]:
    """Every record of an MCAP file in file order, stopping quietly where a truncated file ends."""
    try:
        with open(path, "rb") as f:
            reader = StreamReader(f, skip_magic=False)
            try:
                yield from reader.records
            except (McapError, EOFError, ValueError, OSError, KeyError, IndexError, AssertionError) as exc:
                yield _Truncated(str(exc))
    except FileNotFoundError:
        raise SwarmbusError(f"{path}: recording not found.") from None


class _Truncated:
    def __init__(self, reason: str) -> None:
        self.reason = reason


def read_recording(path: str | Path, decode: bool = True, topics: set[str] | None = None) -> Recording:
    """Read a recording as far as it goes; messages keep file order."""
    path = Path(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[RecordedMessage] = []
    metadata: dict[str, dict[str, str]] = {}
    truncated = True
    sim_time = False
    for record in iter_records(path):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            topic = channels[record.channel_id].topic
            if topics is None or topic in topics:
                data = json.loads(record.data) if decode else {"_raw": record.data}
                if sim_time:  # publish_time is the wall receipt; the stamp is the JSON's
                    stamp = data["stamp_ns"] if "stamp_ns" in data else _stamp_of(record.data, 0)
                    messages.append(RecordedMessage(topic, int(stamp), record.log_time, data, record.publish_time))
                else:
                    messages.append(RecordedMessage(topic, record.publish_time, record.log_time, data,
                                                    record.log_time))
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
            sim_time = sim_time or (record.name == TIME_BASE_RECORD and record.metadata.get("log_time") == "sim")
        elif isinstance(record, _Truncated):
            truncated = True
            break
        elif type(record).__name__ == "Footer":
            truncated = False
    schema_names = {c.topic: schemas[c.schema_id].name for c in channels.values() if c.schema_id in schemas}
    return Recording(path, messages, metadata, schema_names, truncated)


def recover(src: str | Path, dst: str | Path, drop_topics: set[str] | frozenset[str] = frozenset()
            ) -> tuple[int, bool]:
    """Copy every readable message and metadata record of ``src`` into a valid MCAP file ``dst``.

    Messages of ``drop_topics`` are left out (studies keep their recordings without camera frames).
    Returns the number of messages written and whether ``src`` was truncated.
    """
    src, dst = Path(src), Path(dst)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(dst, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start(profile="", library="swarmbus recover")
        new_schema: dict[int, int] = {}
        new_channel: dict[int, int] = {}
        count = 0
        truncated = True
        for record in iter_records(src):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Message):
                ch = channels[record.channel_id]
                if ch.topic in drop_topics:
                    continue
                if ch.schema_id not in new_schema:
                    s = schemas[ch.schema_id]
                    new_schema[ch.schema_id] = writer.register_schema(s.name, s.encoding, s.data)
                if ch.id not in new_channel:
                    new_channel[ch.id] = writer.register_channel(ch.topic, ch.message_encoding,
                                                                 new_schema[ch.schema_id], dict(ch.metadata))
                writer.add_message(new_channel[ch.id], record.log_time, record.data, record.publish_time,
                                   record.sequence)
                count += 1
            elif type(record).__name__ == "Footer":
                truncated = False
        writer.finish()
    return count, truncated
