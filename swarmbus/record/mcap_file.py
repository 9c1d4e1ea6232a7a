"""Recording runs to MCAP and reading them back, truncated and damaged files included.

Each topic becomes a channel with the JSON Schema of its message type (Foxglove's schema name where one
fits). Under the wall clock publish_time is the message's ``stamp_ns`` and log_time the wall time of receipt;
under the sim clock log_time is the simulated time on the run's real date (wall start plus ``stamp_ns``), so
viewers play at the simulated rate, and publish_time keeps the wall time of receipt. The run's resolved
profile, plugin versions, seeds and git revision are written as metadata first, so even a truncated file
explains itself. Completed chunks go straight to the file, so a recorder killed outright loses at most the
chunk it was filling, and a recorder restarted in the same run (``continue_run``) copies what its file holds
into the new file before it goes on, so the run stays one file.

Reading is lenient record by record: a chunk that fails to decompress or fails its CRC is skipped and
counted (its messages from the message index that follows it, its time span from its header), and reading
goes on after it; where a record's length itself is damaged, the reader searches for the next intact chunk.
A file that does not start with the MCAP magic is refused with one sentence.
"""

from __future__ import annotations

import contextlib
import io
import json
import mmap
import os
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import msgspec
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, MessageIndex, Metadata, Schema, Statistics
from mcap.stream_reader import breakup_chunk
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
                 continue_run: bool = False, sim_epoch_ns: int | None = None) -> None:
        self.path = Path(path)
        #: Under the sim clock, the wall time at which simulated time 0 is placed (log_time = this + stamp_ns).
        self.sim_epoch_ns = sim_epoch_ns
        self.path.parent.mkdir(parents=True, exist_ok=True)
        #: With ``continue_run`` (a restarted recorder), what the file held before: moved aside, then copied in.
        earlier = self._set_aside() if continue_run else None
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in finish()
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
        self._writer.start(profile="", library="swarmbus")
        self._schemas = {t: (schema_name(tp, t), json.dumps(json_schema(tp))) for t, tp in TOPICS.items()}
        self._schemas.update({t: (name, text) for t, (name, text) in (schemas or {}).items()})
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        #: What a continued run salvaged from the file it continues (None for a fresh recording).
        self.continued: Salvage | None = None
        if earlier is not None:
            self.continued = self._copy_from(earlier)
            self._file.flush()
            os.fsync(self._file.fileno())
            earlier.unlink()
        else:
            for name, data in (metadata or {}).items():
                self._writer.add_metadata(name, data)
            if sim_epoch_ns is not None:
                self._writer.add_metadata(TIME_BASE_RECORD, {"log_time": "sim", "sim_epoch_ns": str(sim_epoch_ns),
                                                             "publish_time": "wall time of receipt"})
        self._finished = False
        self._chunk_started = time.monotonic()
        self.chunk_seconds = chunk_seconds

    def _set_aside(self) -> Path | None:
        """Move the file of the run so far to ``PATH.before-restart`` (kept there if a copy was under way)."""
        aside = self.path.with_name(self.path.name + ".before-restart")
        if aside.exists():  # an earlier restart died while copying: that file is still the whole run
            return aside
        if not self.path.exists() or self.path.stat().st_size == 0:
            return None
        os.replace(self.path, aside)
        return aside

    def _copy_from(self, earlier: Path) -> Salvage:
        """Every readable record of the earlier file into this one, on the same channels and sequences."""
        salvage = Salvage()
        channels: dict[int, Channel] = {}
        for record in iter_records(earlier, salvage):
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                self._writer.add_metadata(record.name, dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channels:
                topic = channels[record.channel_id].topic
                self._writer.add_message(self._channel(topic), log_time=record.log_time, data=record.data,
                                         publish_time=record.publish_time, sequence=record.sequence)
                self.counts[topic] = max(self.counts.get(topic, 0), record.sequence + 1)
                salvage.messages += 1
        return salvage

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
        # a sender's stamp is not trusted to fit MCAP's unsigned 64-bit times: outside them, the receipt time
        log_time, publish_time = (t if 0 <= t < _TIME_LIMIT else log_time_ns for t in (log_time, publish_time))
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


#: MCAP's times are unsigned 64-bit nanoseconds.
_TIME_LIMIT = 2 ** 64


def _stamp_of(data: bytes, default: int) -> int:
    # The header's stamp_ns is the first key that the encoder writes; avoid parsing large frames in full.
    head = data[:64]
    if head.startswith(b'{"stamp_ns":'):
        digits = head[12:].split(b",", 1)[0].split(b"}", 1)[0]
        if digits.isdigit():
            return int(digits)
    try:
        return int(json.loads(data).get("stamp_ns", default))
    except (ValueError, AttributeError, TypeError, OverflowError):
        return default


MAGIC = b"\x89MCAP0\r\n"
#: Records a reader parses; any other opcode where a record should start means the bytes are damaged.
_KNOWN_OPCODES = {int(op) for op in Opcode}
_PARSERS: dict[int, Any] = {Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read, Opcode.CHUNK: Chunk.read,
                            Opcode.MESSAGE_INDEX: MessageIndex.read, Opcode.METADATA: Metadata.read,
                            Opcode.DATA_END: DataEnd.read, Opcode.FOOTER: Footer.read,
                            Opcode.STATISTICS: Statistics.read}


@dataclass
class Salvage:
    """What reading a damaged file skipped: chunks and the messages and seconds (log time) they held."""

    messages: int = 0
    #: Messages read from the file's chunks (all topics).
    seen: int = 0
    lost_chunks: int = 0
    #: Messages in skipped chunks: the file's statistics minus those read when it has them, else from the
    #: message indexes after the damaged chunks; None when neither can tell.
    lost_messages: int | None = 0
    #: Log-time gaps around the damage: from the last message read before it to the first one after.
    lost_s: float = 0.0
    skipped_bytes: int = 0
    truncated: bool = True
    #: The message count the file's own statistics state (None when its summary is missing).
    stated_messages: int | None = None
    problems: list[str] = field(default_factory=list)

    def describe(self) -> str:
        """One sentence of what was lost, or that nothing was."""
        parts = []
        if self.lost_chunks:
            n = "an unknown number of" if self.lost_messages is None else str(self.lost_messages)
            parts.append(f"{self.lost_chunks} damaged chunk(s) skipped, {n} message(s) over {self.lost_s:.2f} s "
                         f"lost")
        if self.skipped_bytes:
            parts.append(f"{self.skipped_bytes} damaged bytes skipped")
        if self.truncated:
            parts.append("the file ends before its footer (the recorder did not finish it)")
        return "; ".join(parts) if parts else "nothing lost"


def not_mcap_error(path: Path) -> SwarmbusError:
    return SwarmbusError(f"{path}: not an MCAP recording (it does not start with the MCAP magic bytes); "
                         f"`swarmbus up` writes recordings as RUN.mcap.")


def iter_records(path: Path, salvage: Salvage | None = None) -> Iterator[Any]:
    """Every readable record of an MCAP file in file order, chunks opened; damage is skipped into ``salvage``.

    Raises SwarmbusError when the file is missing or is not MCAP at all.
    """
    path = Path(path)
    salvage = salvage if salvage is not None else Salvage()
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed below
    except FileNotFoundError:
        raise SwarmbusError(f"{path}: recording not found.") from None
    except IsADirectoryError:
        raise SwarmbusError(f"{path}: is a folder, not an MCAP recording.") from None
    with f:
        size = os.fstat(f.fileno()).st_size
        if size < len(MAGIC):
            raise not_mcap_error(path)
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            if data[:len(MAGIC)] != MAGIC:
                raise not_mcap_error(path)
            yield from _walk(data, size, salvage)


def _walk(data: mmap.mmap, size: int, salvage: Salvage) -> Iterator[Any]:
    for record in _walk_records(data, size, salvage):
        if isinstance(record, Message):
            salvage.seen += 1
        yield record
    if salvage.stated_messages is not None and salvage.lost_chunks + salvage.skipped_bytes:
        salvage.lost_messages = max(0, salvage.stated_messages - salvage.seen)


def _walk_records(data: mmap.mmap, size: int, salvage: Salvage) -> Iterator[Any]:
    pos = len(MAGIC)
    after_lost_chunk = False
    last_t: int | None = None  # log time of the last message read
    gap_open = False  # damage was skipped since that message
    while pos + 9 <= size:
        opcode = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if opcode not in _KNOWN_OPCODES or end > size:
            nxt = _chunk_ahead(data, pos + 1, size)
            if nxt is None and opcode in _KNOWN_OPCODES:
                return  # the file simply ends inside its last record: truncated
            if nxt is None:
                salvage.skipped_bytes += size - pos
                salvage.problems.append(f"damaged bytes at offset {pos}; no intact chunk follows")
                return
            salvage.skipped_bytes += nxt - pos
            salvage.problems.append(f"damaged bytes at offsets {pos}..{nxt} skipped")
            salvage.lost_messages = None  # what they held is unknown
            gap_open = True
            pos = nxt
            continue
        parser = _PARSERS.get(opcode)
        record = None
        if parser is not None:
            try:
                body = ReadDataStream(io.BytesIO(data[pos + 9:end]))
                record = parser(body)
            except Exception as exc:  # a damaged record: note it, go on after it
                salvage.problems.append(f"unreadable record (opcode {opcode:#x}) at offset {pos}: {exc}")
                if opcode == Opcode.CHUNK:
                    salvage.lost_chunks += 1
                    after_lost_chunk = gap_open = True
                pos = end
                continue
        pos = end
        if isinstance(record, Chunk):
            try:
                inner = breakup_chunk(record, validate_crc=True)
            except Exception as exc:
                salvage.lost_chunks += 1
                salvage.problems.append(f"damaged chunk at offset {pos - 9 - length} skipped: "
                                        f"{type(exc).__name__}: {exc}")
                after_lost_chunk = gap_open = True
                continue
            after_lost_chunk = False
            for rec in inner:
                if isinstance(rec, Message):
                    if gap_open and last_t is not None:
                        salvage.lost_s += max(0, rec.log_time - last_t) * 1e-9
                    gap_open = False
                    last_t = rec.log_time
                yield rec
        elif isinstance(record, MessageIndex):
            if after_lost_chunk and salvage.lost_messages is not None:
                salvage.lost_messages += len(record.records)
        elif isinstance(record, Statistics):
            salvage.stated_messages = record.message_count
            yield record
        elif isinstance(record, Footer):
            salvage.truncated = False
            yield record
            return
        elif record is not None:
            after_lost_chunk = False
            yield record


def _chunk_ahead(data: mmap.mmap, start: int, size: int) -> int | None:
    """The offset of the next intact chunk record (it parses and passes its CRC) after ``start``, or None."""
    pos = start
    chunk_op = bytes([Opcode.CHUNK])
    while True:
        pos = data.find(chunk_op, pos, size)
        if pos < 0 or pos + 9 > size:
            return None
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if pos + 9 + length <= size and length >= 40:
            with contextlib.suppress(Exception):
                chunk = Chunk.read(ReadDataStream(io.BytesIO(data[pos + 9:pos + 9 + length])))
                if chunk.uncompressed_crc:
                    breakup_chunk(chunk, validate_crc=True)
                    return pos
        pos += 1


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
    """Everything read from an MCAP file; ``truncated`` says whether it ended before its footer.

    ``invalid`` counts messages that were recorded but are not valid JSON of their topic's type (recordings
    made before the recorder set such messages aside on ``dropped``); readers skip them. ``salvage`` says
    what damage was skipped.
    """

    path: Path
    messages: list[RecordedMessage]
    metadata: dict[str, dict[str, str]]
    schemas: dict[str, str]
    truncated: bool
    invalid: dict[str, int] = field(default_factory=dict)
    salvage: Salvage = field(default_factory=Salvage)

    def topic(self, name: str) -> list[RecordedMessage]:
        return [m for m in self.messages if m.topic == name]

    @property
    def topics(self) -> set[str]:
        return {m.topic for m in self.messages}


def read_recording(path: str | Path, decode: bool = True, topics: set[str] | None = None) -> Recording:
    """Read a recording as far as it goes; messages keep file order.

    With ``decode``, each message of a builtin topic is checked against its type as the nodes check it, so
    a message that a node would have dropped never reaches metrics or figures (counted in ``invalid``).
    """
    path = Path(path)
    salvage = Salvage()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[RecordedMessage] = []
    metadata: dict[str, dict[str, str]] = {}
    invalid: dict[str, int] = {}
    orphans: list[Message] = []  # messages whose channel was in a damaged chunk; its summary copy may follow
    sim_time = False
    for record in iter_records(path, salvage):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            if record.channel_id not in channels:
                orphans.append(record)
                continue
            _add(messages, invalid, channels[record.channel_id].topic, record, decode, topics, sim_time)
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
            sim_time = sim_time or (record.name == TIME_BASE_RECORD and record.metadata.get("log_time") == "sim")
    for record in orphans:
        if record.channel_id in channels:
            _add(messages, invalid, channels[record.channel_id].topic, record, decode, topics, sim_time)
        elif salvage.lost_messages is not None:
            salvage.lost_messages += 1
    if orphans:
        messages.sort(key=lambda m: m.log_time_ns)
    schema_names = {c.topic: schemas[c.schema_id].name for c in channels.values() if c.schema_id in schemas}
    return Recording(path, messages, metadata, schema_names, salvage.truncated, invalid, salvage)


_validators = {t: msgspec.json.Decoder(tp) for t, tp in TOPICS.items()}
_any_json = msgspec.json.Decoder()


def _add(messages: list[RecordedMessage], invalid: dict[str, int], topic: str, record: Message, decode: bool,
         topics: set[str] | None, sim_time: bool) -> None:
    """Append one message read back; under the sim time base (log_time simulated, publish_time the wall time of
    receipt) its stamp is the JSON's."""
    if topics is not None and topic not in topics:
        return

    def keep(data: dict[str, Any]) -> None:
        if sim_time:
            stamp = data.get("stamp_ns") if isinstance(data.get("stamp_ns"), int) else _stamp_of(record.data, 0)
            messages.append(RecordedMessage(topic, int(stamp), record.log_time, data, record.publish_time))
        else:
            messages.append(RecordedMessage(topic, record.publish_time, record.log_time, data, record.log_time))

    if not decode:
        keep({"_raw": record.data})
        return
    try:
        validator = _validators.get(topic)
        full = msgspec.to_builtins(validator.decode(record.data)) if validator is not None else None
        try:
            data = _any_json.decode(record.data)
        except msgspec.DecodeError:
            if full is None:
                raise
            # Valid for its type, with an unknown field msgspec will not hold untyped (an integer beyond 64
            # bits, say): Python's parser takes it.
            data = json.loads(record.data)
        if full is not None:  # defaults of absent fields filled in as JSON would have them
            for key, value in full.items():
                if key not in data:
                    data[key] = list(value) if isinstance(value, tuple) else value
        if not isinstance(data, dict):
            raise msgspec.ValidationError("not a JSON object")
    except msgspec.DecodeError:
        invalid[topic] = invalid.get(topic, 0) + 1
        return
    keep(data)


def recover(src: str | Path, dst: str | Path, drop_topics: set[str] | frozenset[str] = frozenset()
            ) -> tuple[int, bool]:
    """Copy every readable message and metadata record of ``src`` into a valid MCAP file ``dst``.

    Messages of ``drop_topics`` are left out (studies keep their recordings without camera frames).
    Returns the number of messages written and whether ``src`` was truncated; :func:`salvage_into` says more.
    """
    result = salvage_into(src, dst, drop_topics)
    return result.messages, result.truncated


def salvage_into(src: str | Path, dst: str | Path, drop_topics: set[str] | frozenset[str] = frozenset()) -> Salvage:
    """:func:`recover` with the full account: messages written, chunks, messages and seconds lost.

    Refuses to write over ``src`` itself (that would destroy the only copy); writes through a temporary
    file beside ``dst`` that replaces it only once complete.
    """
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.exists() and os.path.samefile(src, dst) or dst.resolve() == src.resolve():
        raise SwarmbusError(f"{dst}: refusing to recover a recording onto itself, which would destroy it; "
                            f"name another output with -o.")
    salvage = Salvage()
    records = iter_records(src, salvage)
    first = next(records, None)  # the not-MCAP check happens before anything is written
    tmp = dst.with_name(dst.name + ".partial")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    orphans: list[Message] = []
    try:
        with open(tmp, "wb") as f:
            writer = Writer(f, compression=CompressionType.ZSTD)
            writer.start(profile="", library="swarmbus recover")
            new_schema: dict[int, int] = {}
            new_channel: dict[int, int] = {}

            def add(record: Message) -> None:
                ch = channels[record.channel_id]
                if ch.topic in drop_topics:
                    return
                if ch.schema_id not in new_schema:
                    sch = schemas.get(ch.schema_id)
                    new_schema[ch.schema_id] = (writer.register_schema(sch.name, sch.encoding, sch.data)
                                                if sch is not None else 0)
                if ch.id not in new_channel:
                    new_channel[ch.id] = writer.register_channel(ch.topic, ch.message_encoding,
                                                                 new_schema[ch.schema_id], dict(ch.metadata))
                writer.add_message(new_channel[ch.id], record.log_time, record.data, record.publish_time,
                                   record.sequence)
                salvage.messages += 1

            for record in _chain(first, records):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                elif isinstance(record, Message):
                    if record.channel_id in channels:
                        add(record)
                    else:
                        orphans.append(record)
            for record in orphans:
                if record.channel_id in channels:
                    add(record)
                elif salvage.lost_messages is not None:
                    salvage.lost_messages += 1
            writer.finish()
        tmp.replace(dst)
    finally:
        tmp.unlink(missing_ok=True)
    return salvage


def _chain(first: Any, rest: Iterator[Any]) -> Iterator[Any]:
    if first is not None:
        yield first
    yield from rest
