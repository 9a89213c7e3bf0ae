"""MCAP source: one message per step, optionally joined with other topics by log time.

Reading uses the official ``mcap`` package for the file structure: its magic check, its record
classes (``Header``, ``Schema``, ``Channel``, ``Chunk``, ``Message``, ``Footer``), and
:func:`mcap.stream_reader.get_chunk_data_stream` for decompression (zstd, lz4) and the chunk
CRC. Two steps are done here instead, for speed, after profiling a 10⁶-message protobuf file
(the library's own path ran at about 8 µs per message through ``iter_messages`` and 4 µs
through ``StreamReader``, against a 5 µs budget for everything):

- the record loop is a plain ``read(9)`` per record that applies ``record_size_limit`` to
  every record and *skips* index records by length (``StreamReader`` parses every Message
  Index entry, two 8-byte reads per message, which was half of its time);
- Message records inside a decompressed chunk are split with one ``struct.unpack_from`` each.

Order: messages are processed in log-time order (ties in file order). A message is released
once a later chunk starts after it (each chunk record states its first log time), so
overlapping chunks are merged while memory holds only the chunks that overlap. A file whose
chunks are so far out of order that a released message is followed by an earlier one is
rejected rather than silently processed out of order.

Decoding: ``json`` with :func:`json.loads`, ``protobuf`` with
``mcap_protobuf.decoder.DecoderFactory``, ``cdr`` (ROS 2, ``ros2msg`` schemas) with
``mcap_ros2.decoder.DecoderFactory``.

Alignment: with ``align``, keys written ``"topic:path"`` come from the latest message on that
topic whose log time is at most ``tolerance`` seconds before (or equal to) the step's log time:
a backward as-of join, so no value comes from the step's future. A message with the same log
time as the step counts as before it, whatever the order in the file.
"""

from __future__ import annotations

import json
import operator
import struct
from collections.abc import Callable, Iterator
from io import BytesIO
from pathlib import Path
from typing import IO, Any

import numpy as np
from google.protobuf.message import DecodeError
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream, read_magic
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from core.errors import LogReadError
from core.logs._convert import NOT_ALIGNED, UNALIGNED, RawBatch
from core.logs._file import FileSource
from core.logs._paths import compile_path, describe_failure, field_names, parse_path
from core.logs.stats import LogStats
from core.spec import LogSpec, split_reference

__all__ = ["McapSource"]

_RECORD_HEADER = struct.Struct("<BQ")
# A Message record's header: opcode, length, channel id, sequence, log time, publish time.
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")
_MESSAGE_DATA_OFFSET = _MESSAGE_RECORD.size - _RECORD_HEADER.size
_OP_MESSAGE = int(Opcode.MESSAGE)
_LOG_TIME = "log time"
# Steps are decoded and their fields extracted in groups of this many messages: large enough
# for the per-group overhead to vanish, small enough that the decoded objects stay small.
_GROUP = 4096
# Raw values wait in Python lists (about 40 bytes per value) until a batch is converted, so a
# batch holds at most this many steps whatever chunk_rows says: chunks are "at most
# chunk_rows" rows, and memory stays near 30 MB instead of growing to chunk_rows steps.
_MAX_BATCH = 1 << 16


_DECODE_ERRORS = (ValueError, DecodeError, McapError, struct.error, IndexError)
_FIELD_ERRORS = (AttributeError, KeyError, IndexError, TypeError)


class _Truncated(Exception):
    """The file ended inside a record or before its footer."""


class _Topic:
    """The keys read from one topic and how to get them out of its decoded messages."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.keys: list[str] = []
        self.paths: list[str] = []
        self.count = 0
        self.mapping: bool | None = None
        self._getters: list[Callable[[Any], Any]] = []
        self._row: Callable[[Any], tuple[Any, ...]] = _unprepared

    def add(self, key: str, path: str) -> None:
        parse_path(path)
        self.keys.append(key)
        self.paths.append(path)

    def prepare(self, decoded: Any) -> None:
        """Build the getters from the first decoded message (dicts for JSON, else objects)."""
        mapping = isinstance(decoded, dict)
        if self.mapping is None:
            self.mapping = mapping
            self._getters = [compile_path(p, mapping=mapping) for p in self.paths]
            self._row = _row_getter(self.paths, self._getters, mapping=mapping)

    def column(self, j: int, messages: list[Any]) -> list[Any]:
        """Values of key ``j`` over ``messages`` (raises on a missing field)."""
        return list(map(self._getters[j], messages))

    def row(self, message: Any) -> tuple[Any, ...]:
        """Values of all keys of one message, as a tuple (raises on a missing field)."""
        return self._row(message)


def _unprepared(message: Any) -> tuple[Any, ...]:
    msg = "a topic's getters are built from its first decoded message; none was decoded yet"
    raise RuntimeError(msg)


def _row_getter(
    paths: list[str], getters: list[Callable[[Any], Any]], *, mapping: bool
) -> Callable[[Any], tuple[Any, ...]]:
    simple = all("[" not in p for p in paths)
    simple = simple and (not mapping or all("." not in p for p in paths))
    if simple and len(paths) > 1:
        # One C-level call for all keys.
        return operator.itemgetter(*paths) if mapping else operator.attrgetter(*paths)
    return lambda message: tuple(g(message) for g in getters)


class McapSource(FileSource):
    """Reads an MCAP log as :class:`RawBatch` objects of at most ``chunk_rows`` steps.

    Use as a context manager; :meth:`batches` may be called once. Message numbers in errors
    and in ``RawBatch.rows`` count the messages of a topic in log-time order, from 1.

    Args:
        path: The MCAP file.
        spec: The log specification (``format == "mcap"``).
        chunk_rows: Largest batch, in steps.
        stats: Receives the topics, the fields found and the number of steps read.
    """

    def __init__(self, path: Path, spec: LogSpec, chunk_rows: int, stats: LogStats) -> None:
        super().__init__(path)
        self._spec = spec
        self._chunk_rows = chunk_rows
        self._stats = stats
        self._limit = spec.record_size_limit
        self.topic = spec.topic or ""
        self._tolerance_ns = round(spec.align.tolerance * 1e9) if spec.align is not None else 0
        self._step = _Topic(self.topic)
        self._topics: dict[str, _Topic] = {self.topic: self._step}
        for key in spec.source_keys():
            topic, path_in_topic = split_reference(key)
            name = topic or self.topic
            self._topics.setdefault(name, _Topic(name)).add(key, path_in_topic)
        self._others = [t for name, t in self._topics.items() if name != self.topic]
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._decoders: dict[int, Callable[[bytes], Any]] = {}
        self._counts: dict[int, int] = {}
        self._wanted: dict[int, _Topic] = {}
        self._protobuf = ProtobufDecoderFactory()
        self._ros2 = Ros2DecoderFactory()

    def where(self, row: int, key: str) -> str:
        """Position text for error messages."""
        if key == _LOG_TIME:
            return f"message {row} on topic {self.topic!r}, log time"
        return f"message {row} on topic {self.topic!r}, field {key!r}"

    def expected(self, code: int, key: str) -> str | None:
        """The expectation behind an alignment failure."""
        if code == UNALIGNED:
            topic = split_reference(key)[0]
            tolerance = self._spec.align.tolerance if self._spec.align else 0.0
            return f"a message on topic {topic!r} at most {tolerance} s before the step"
        return None

    # ----------------------------------------------------------------------------------------
    # Steps
    # ----------------------------------------------------------------------------------------

    def batches(self) -> Iterator[RawBatch]:
        """Yield the raw batches of steps in log-time order."""
        file = self._check_open()
        self._check_topics_from_summary(file)
        steps = _Steps(self)
        for group in self._ordered():
            if not self._others:
                steps.add_group(group)
            else:
                steps.add_aligned(group)
            yield from steps.batches(final=False)
        steps.flush_pending()
        yield from steps.batches(final=True)
        self._stats.topics = self._topic_counts()
        self._require_topics({c.topic for c in self._channels.values()})

    def decode(
        self, topic: _Topic, channel_id: int, payloads: list[bytes], first: int
    ) -> list[Any]:
        """Decode messages of one channel of ``topic`` (``first``: 1-based index on the topic)."""
        decoder = self._decoders.get(channel_id)
        if decoder is None:
            decoder = self._decoder_for(self._channels[channel_id])
            self._decoders[channel_id] = decoder
        try:
            decoded = list(map(decoder, payloads))
        except _DECODE_ERRORS as group_error:
            for i, payload in enumerate(payloads):
                try:
                    decoder(payload)
                except _DECODE_ERRORS as err:
                    raise self._decode_error(topic, channel_id, first + i, err) from None
            raise self._decode_error(topic, channel_id, first, group_error) from None
        if decoded:
            self._check_kind(topic, decoded[0])
        return decoded

    def _decode_error(
        self, topic: _Topic, channel_id: int, number: int, err: Exception
    ) -> LogReadError:
        encoding = self._channels[channel_id].message_encoding
        msg = (
            f"Cannot read {self.path}: message {number} on topic {topic.name!r} "
            f"cannot be decoded as {encoding}: {err}"
        )
        return LogReadError(msg, file=self.path, topic=topic.name, message_index=number)

    def _check_kind(self, topic: _Topic, decoded: Any) -> None:
        if topic.mapping is None:
            topic.prepare(decoded)
            if topic is self._step:
                self._stats.columns = field_names(decoded)
        elif topic.mapping != isinstance(decoded, dict):
            msg = (
                f"Cannot read {self.path}: topic {topic.name!r} mixes JSON and binary message "
                "encodings; expected one encoding per topic"
            )
            raise LogReadError(msg, file=self.path, topic=topic.name)

    def _decoder_for(self, channel: Channel) -> Callable[[bytes], Any]:
        schema = self._schemas.get(channel.schema_id)
        if channel.message_encoding == "json":
            return json.loads
        try:
            for factory in (self._protobuf, self._ros2):
                decoder = factory.decoder_for(channel.message_encoding, schema)
                if decoder is not None:
                    return decoder
        except (McapError, ValueError, TypeError, DecodeError) as err:
            msg = (
                f"Cannot read {self.path}: the schema of topic {channel.topic!r} cannot be "
                f"used: {err}"
            )
            raise LogReadError(msg, file=self.path, topic=channel.topic) from None
        schema_encoding = schema.encoding if schema is not None else "none"
        msg = (
            f"Cannot read {self.path}: topic {channel.topic!r} has message encoding "
            f"{channel.message_encoding!r} with schema encoding {schema_encoding!r}; expected "
            "json, protobuf (protobuf schema) or cdr (ros2msg schema)"
        )
        raise LogReadError(
            msg, file=self.path, topic=channel.topic, encoding=channel.message_encoding
        )

    def field_error(self, topic: _Topic, decoded: Any, number: int) -> LogReadError:
        """The error for a message of ``topic`` that lacks one of the requested fields."""
        for key, path in zip(topic.keys, topic.paths, strict=True):
            try:
                compile_path(path, mapping=isinstance(decoded, dict))(decoded)
            except _FIELD_ERRORS:
                detail = describe_failure(decoded, path)
                msg = (
                    f"Cannot read {self.path}: message {number} on topic {topic.name!r}, "
                    f"field {path!r}: {detail}"
                )
                return LogReadError(
                    msg, file=self.path, message_index=number, topic=topic.name, field=key
                )
        msg = f"Cannot read {self.path}: message {number} on topic {topic.name!r} is unreadable"
        return LogReadError(msg, file=self.path, message_index=number, topic=topic.name)

    # ----------------------------------------------------------------------------------------
    # Topics
    # ----------------------------------------------------------------------------------------

    def _check_topics_from_summary(self, file: IO[bytes]) -> None:
        """Fail before reading anything when an indexed file lacks a requested topic."""
        try:
            summary = SeekingReader(file, record_size_limit=self._limit).get_summary()
        except (McapError, struct.error, ValueError, EOFError):
            # No usable summary (unindexed, truncated or corrupt): the streaming pass decides.
            summary = None
        finally:
            file.seek(0)
        if summary is not None and summary.channels:
            self._require_topics({c.topic for c in summary.channels.values()})

    def _require_topics(self, present: set[str]) -> None:
        missing = [t for t in self._topics if t not in present]
        if missing:
            what = "topic" if len(missing) == 1 else "topics"
            shown = missing[0] if len(missing) == 1 else missing
            msg = (
                f"Cannot read {self.path}: {what} {shown!r} not found; the file has topics "
                f"{sorted(present)!r}"
            )
            raise LogReadError(msg, file=self.path, missing=missing, found=sorted(present))

    def _topic_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for channel_id, n in self._counts.items():
            topic = self._channels[channel_id].topic
            counts[topic] = counts.get(topic, 0) + n
        return dict(sorted(counts.items()))

    def topic_of(self, channel_id: int) -> _Topic:
        """The requested topic that a wanted channel belongs to."""
        return self._wanted[channel_id]

    @property
    def step_topic(self) -> _Topic:
        """The topic whose messages are the steps."""
        return self._step

    @property
    def other_topics(self) -> list[_Topic]:
        """The topics joined onto the steps by alignment."""
        return self._others

    @property
    def chunk_rows(self) -> int:
        """Largest batch, in steps."""
        return self._chunk_rows

    @property
    def tolerance_ns(self) -> int:
        """Alignment tolerance in nanoseconds."""
        return self._tolerance_ns

    @property
    def stats(self) -> LogStats:
        """The statistics being filled."""
        return self._stats

    # ----------------------------------------------------------------------------------------
    # Records, in log-time order
    # ----------------------------------------------------------------------------------------

    def _ordered(self) -> Iterator[_Released]:
        """Groups of wanted messages, together in log-time order (ties in file order)."""
        buffer = _Released([], [], [])
        last = -1
        for start, group in self._message_groups():
            if buffer.times:
                out, buffer = buffer.split(start)
                if out.times:
                    if out.times[0] < last:
                        raise self._disorder(out.times[0], last)
                    last = out.times[-1]
                    yield out
            buffer.extend(group)
        if buffer.times:
            out, _ = buffer.split(None)
            if out.times[0] < last:
                raise self._disorder(out.times[0], last)
            yield out

    def _disorder(self, found: int, last: int) -> LogReadError:
        msg = (
            f"Cannot read {self.path}: messages are not in log-time order across chunks: a "
            f"message at log time {found} ns comes after one at {last} ns was already read; "
            "re-record or sort the file (e.g. 'mcap sort')"
        )
        return LogReadError(msg, file=self.path, found=found, last=last)

    def _message_groups(self) -> Iterator[tuple[int, _Released]]:
        """``(first log time, wanted messages)`` per chunk or loose message, in file order."""
        try:
            for record in self._records():
                if isinstance(record, Chunk):
                    yield record.message_start_time, self._chunk_messages(record)
                elif isinstance(record, Message):
                    self._count_message(record.channel_id)
                    if record.channel_id in self._wanted:
                        loose = _Released([record.log_time], [record.channel_id], [record.data])
                        yield record.log_time, loose
                elif isinstance(record, Schema):
                    self._schemas[record.id] = record
                elif isinstance(record, Channel):
                    self._add_channel(record)
        except _Truncated as err:
            msg = f"Cannot read {self.path}: the MCAP file is truncated ({err})"
            raise LogReadError(msg, file=self.path) from None
        except (McapError, CRCValidationError, struct.error, ValueError, EOFError) as err:
            detail = str(err) or type(err).__name__
            msg = f"Cannot read {self.path}: the MCAP file is corrupt ({detail})"
            raise LogReadError(msg, file=self.path) from None

    def _records(self) -> Iterator[Schema | Channel | Chunk | Message]:
        """Schema, Channel, Chunk and loose Message records up to the footer."""
        file = self._check_open()
        file.seek(0)
        if not file.read(1):
            msg = "it is empty"
            raise _Truncated(msg)
        file.seek(0)
        read_magic(ReadDataStream(file))
        while True:
            head = file.read(9)
            if len(head) < 9:
                msg = "it ends before its footer"
                raise _Truncated(msg)
            opcode, length = _RECORD_HEADER.unpack(head)
            if length > self._limit:
                err = RecordLengthLimitExceeded(opcode, length, self._limit)
                msg = (
                    f"Cannot read {self.path}: {err}; the limit is log.record_size_limit = "
                    f"{self._limit} bytes"
                )
                raise LogReadError(msg, file=self.path, limit=self._limit, length=length)
            if opcode not in _PARSED:
                file.seek(length, 1)
                continue
            body = file.read(length)
            if len(body) < length:
                msg = f"a {Opcode(opcode).name} record needs {length} bytes, {len(body)} remain"
                raise _Truncated(msg)
            stream = ReadDataStream(BytesIO(body))
            if opcode == Opcode.FOOTER:
                Footer.read(stream)
                read_magic(ReadDataStream(file))
                return
            if opcode == Opcode.MESSAGE:
                yield Message.read(stream, length)
            else:
                yield _PARSED[opcode].read(stream)

    def _count_message(self, channel_id: int) -> None:
        self._counts[channel_id] = self._counts.get(channel_id, 0) + 1
        if channel_id not in self._channels:
            msg = f"a message refers to channel {channel_id}, which has no Channel record"
            raise McapError(msg)

    def _add_channel(self, channel: Channel) -> None:
        self._channels[channel.id] = channel
        self._counts.setdefault(channel.id, 0)
        if channel.topic in self._topics:
            self._wanted[channel.id] = self._topics[channel.topic]

    def _chunk_messages(self, chunk: Chunk) -> _Released:
        if chunk.uncompressed_size > self._limit:
            msg = (
                f"Cannot read {self.path}: a chunk of {chunk.uncompressed_size} bytes "
                f"(uncompressed) exceeds the record size limit of {self._limit} bytes "
                "(log.record_size_limit)"
            )
            raise LogReadError(msg, file=self.path, limit=self._limit)
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(length)
        out = _Released([], [], [])
        wanted = self._wanted
        counts = self._counts
        unpack_record = _RECORD_HEADER.unpack_from
        unpack_message = _MESSAGE_RECORD.unpack_from
        add_time, add_channel, add_payload = (
            out.times.append,
            out.channels.append,
            out.payloads.append,
        )
        pos = 0
        while pos < length:
            if length - pos >= _MESSAGE_RECORD.size:
                # Read the record header and, if it is a message, its header in one call.
                opcode, size, channel_id, _, log_time, _ = unpack_message(data, pos)
            else:
                opcode, size = unpack_record(data, pos)
                channel_id = log_time = -1
            body = pos + 9
            pos = body + size
            if pos > length:
                msg = f"a record in a chunk runs past the chunk's end ({pos} > {length} bytes)"
                raise McapError(msg)
            if opcode == _OP_MESSAGE:
                if size < _MESSAGE_DATA_OFFSET:
                    msg = f"a message record of {size} bytes is shorter than its header"
                    raise McapError(msg)
                if channel_id in wanted:
                    add_time(log_time)
                    add_channel(channel_id)
                    add_payload(data[body + _MESSAGE_DATA_OFFSET : pos])
                    counts[channel_id] += 1
                else:
                    self._count_message(channel_id)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                record_stream = ReadDataStream(BytesIO(data[body:pos]))
                if opcode == Opcode.SCHEMA:
                    schema = Schema.read(record_stream)
                    self._schemas[schema.id] = schema
                else:
                    self._add_channel(Channel.read(record_stream))
        return out


_PARSED: dict[int, Any] = {
    Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel,
    Opcode.CHUNK: Chunk,
    Opcode.MESSAGE: Message,
    Opcode.FOOTER: Footer,
}


class _Released:
    """Messages as three parallel lists: log times (ns), channel ids, payloads."""

    def __init__(self, times: list[int], channels: list[int], payloads: list[bytes]) -> None:
        self.times = times
        self.channels = channels
        self.payloads = payloads

    def extend(self, other: _Released) -> None:
        self.times.extend(other.times)
        self.channels.extend(other.channels)
        self.payloads.extend(other.payloads)

    def split(self, upto: int | None) -> tuple[_Released, _Released]:
        """``(messages with log time ≤ upto in log-time order, the rest in file order)``."""
        t = np.array(self.times, dtype=np.uint64)
        if t.size > 1 and bool(np.all(t[1:] >= t[:-1])):
            cut = t.size if upto is None else int(np.searchsorted(t, upto, "right"))
            head = _Released(self.times[:cut], self.channels[:cut], self.payloads[:cut])
            tail = _Released(self.times[cut:], self.channels[cut:], self.payloads[cut:])
            return head, tail
        order = np.argsort(t, kind="stable")
        cut = t.size if upto is None else int(np.searchsorted(t[order], upto, "right"))
        return self._take(order[:cut]), self._take(np.sort(order[cut:]))

    def _take(self, index: Any) -> _Released:
        return _Released(
            [self.times[i] for i in index],
            [self.channels[i] for i in index],
            [self.payloads[i] for i in index],
        )


class _Steps:
    """Collects step messages into per-key columns and cuts them into raw batches."""

    def __init__(self, source: McapSource) -> None:
        self._source = source
        self._step = source.step_topic
        self._others = source.other_topics
        self._keys = [k for t in [self._step, *self._others] for k in t.keys]
        self._columns: list[list[Any]] = [[] for _ in self._keys]
        self._numbers: list[int] = []
        self._times: list[int] = []
        # Decoded step messages waiting for their fields to be extracted, with (aligned path)
        # the latest value tuple of every other topic at their log time.
        self._messages: list[Any] = []
        self._message_times: list[int] = []
        self._aligned: list[list[tuple[Any, ...] | None]] = [[] for _ in self._others]
        self._latest: dict[str, tuple[int, tuple[Any, ...]]] = {}
        self._pending: list[tuple[int, Any]] = []

    def add_group(self, group: _Released) -> None:
        """Add step messages (single-topic logs: every message is a step)."""
        source = self._source
        step = self._step
        for start in range(0, len(group.times), _GROUP):
            stop = start + _GROUP
            payloads = group.payloads[start:stop]
            channels = group.channels[start:stop]
            first = step.count + 1
            if channels.count(channels[0]) == len(channels):
                decoded = source.decode(step, channels[0], payloads, first)
            else:
                decoded = [
                    source.decode(step, c, [p], first + i)[0]
                    for i, (c, p) in enumerate(zip(channels, payloads, strict=True))
                ]
            step.count += len(decoded)
            source.stats.rows_read += len(decoded)
            self._messages.extend(decoded)
            self._message_times.extend(group.times[start:stop])
            self._extract()

    def add_aligned(self, group: _Released) -> None:
        """Add messages of the step topic and the aligned topics, in log-time order."""
        source = self._source
        for log_time, channel_id, payload in zip(
            group.times, group.channels, group.payloads, strict=True
        ):
            if self._pending and log_time > self._pending[-1][0]:
                self.flush_pending()
            topic = source.topic_of(channel_id)
            topic.count += 1
            decoded = source.decode(topic, channel_id, [payload], topic.count)[0]
            if topic is self._step:
                source.stats.rows_read += 1
                self._pending.append((log_time, decoded))
            else:
                try:
                    values = topic.row(decoded)
                except _FIELD_ERRORS:
                    raise source.field_error(topic, decoded, topic.count) from None
                self._latest[topic.name] = (log_time, values)
        if len(self._messages) >= _GROUP:
            self._extract()

    def flush_pending(self) -> None:
        """Attach the aligned values to the steps waiting at the current log time."""
        tolerance = self._source.tolerance_ns
        for log_time, decoded in self._pending:
            self._messages.append(decoded)
            self._message_times.append(log_time)
            for j, other in enumerate(self._others):
                seen = self._latest.get(other.name)
                ok = seen is not None and log_time - seen[0] <= tolerance
                self._aligned[j].append(seen[1] if ok and seen is not None else None)
        self._pending.clear()

    def _extract(self) -> None:
        messages = self._messages
        if not messages:
            return
        step = self._step
        first = step.count - len(self._pending) - len(messages) + 1
        try:
            columns = [step.column(j, messages) for j in range(len(step.keys))]
        except _FIELD_ERRORS:
            # Find the first message that lacks a field, to name it.
            for i, message in enumerate(messages):
                try:
                    step.row(message)
                except _FIELD_ERRORS:
                    raise self._source.field_error(step, message, first + i) from None
            raise self._source.field_error(step, messages[0], first) from None
        for j, other in enumerate(self._others):
            refs = self._aligned[j]
            for k in range(len(other.keys)):
                columns.append([NOT_ALIGNED if r is None else r[k] for r in refs])
            refs.clear()
        for target, values in zip(self._columns, columns, strict=True):
            target.extend(values)
        self._numbers.extend(range(first, first + len(messages)))
        self._times.extend(self._message_times)
        messages.clear()
        self._message_times.clear()

    def batches(self, *, final: bool) -> Iterator[RawBatch]:
        """Raw batches of ``chunk_rows`` steps (and the remainder when ``final``)."""
        if final:
            self._extract()
        size = min(self._source.chunk_rows, _MAX_BATCH)
        while len(self._numbers) >= size or (final and self._numbers):
            n = min(size, len(self._numbers))
            columns = {k: c[:n] for k, c in zip(self._keys, self._columns, strict=True)}
            yield RawBatch(
                columns=columns,
                rows=np.array(self._numbers[:n], dtype=np.int64),
                time=np.array(self._times[:n], dtype=np.int64) / 1e9,
            )
            for c in self._columns:
                del c[:n]
            del self._numbers[:n], self._times[:n]
