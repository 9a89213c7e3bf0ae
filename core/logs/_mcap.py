"""MCAP source: one message per step, optionally joined with other topics by log time.

The file is read in one sequential pass with the official ``mcap`` package's
:class:`~mcap.stream_reader.StreamReader` (``emit_chunks=True``), which applies the record-size
limit to every record and reports truncation; chunks are decompressed (zstd, lz4) and
CRC-checked with :func:`mcap.stream_reader.get_chunk_data_stream`. The Message records inside a
decompressed chunk are then split with one ``struct.unpack_from`` each instead of the
library's per-record stream objects: profiling a 10⁶-message file showed the library's record
parsing at about 4 µs per message (8 µs through ``iter_messages``), which alone would miss the
200 k messages/s target; schema and channel records inside chunks still go through the
library's record classes.

Order: messages are processed in log-time order (ties in file order). Chunks are buffered and
a message is released once a later chunk starts after it (each chunk record states its first
log time), so overlapping chunks are merged; memory holds only the overlapping chunks. A file
whose chunks are so far out of order that a released message is followed by an earlier one is
rejected rather than silently reordered wrongly.

Decoding: ``json`` messages with :func:`json.loads`, ``protobuf`` with
``mcap_protobuf.decoder.DecoderFactory``, ``cdr`` (ROS 2) with ``mcap_ros2.decoder.DecoderFactory``.

Alignment: with ``align``, keys written ``"topic:path"`` come from the latest message on that
topic whose log time is within ``tolerance`` seconds at or before the step's log time (a
backward as-of join: no value from the step's future). Messages with the same log time as the
step count as before it.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Iterator
from io import BytesIO
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from google.protobuf.message import DecodeError
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError, RecordLengthLimitExceeded
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, get_chunk_data_stream
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from core.errors import LogReadError
from core.logs._convert import NOT_ALIGNED, UNALIGNED, RawBatch
from core.logs._paths import compile_path, describe_failure, field_names, parse_path
from core.logs.stats import LogStats
from core.spec import LogSpec, split_reference

__all__ = ["McapSource"]

_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05
_RECORD_HEADER = struct.Struct("<BQ")
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_LOG_TIME = "log time"

Released = tuple[int, int, bytes]  # log time (ns), channel id, payload


class _Topic:
    """The keys read from one topic and how to get them out of its decoded messages."""

    def __init__(self, name: str, keys: list[str], paths: list[str]) -> None:
        self.name = name
        self.keys = keys
        self.paths = paths
        self.count = 0
        self.getters: dict[int, Callable[[Any], tuple[Any, ...]]] = {}

    def getter(self, channel_id: int, decoded: Any) -> Callable[[Any], tuple[Any, ...]]:
        """The value getter for messages of ``channel_id``, built from its first message."""
        getter = self.getters.get(channel_id)
        if getter is None:
            getter = _tuple_getter(self.paths, mapping=isinstance(decoded, dict))
            self.getters[channel_id] = getter
        return getter


def _tuple_getter(paths: list[str], *, mapping: bool) -> Callable[[Any], tuple[Any, ...]]:
    getters = [compile_path(p, mapping=mapping) for p in paths]
    if len(getters) == 1:
        only = getters[0]
        return lambda message: (only(message),)
    return lambda message: tuple(g(message) for g in getters)


class McapSource:
    """Reads an MCAP log as :class:`RawBatch` objects of at most ``chunk_rows`` steps.

    Use as a context manager; :meth:`batches` may be called once.

    Args:
        path: The MCAP file.
        spec: The log specification (``format == "mcap"``).
        chunk_rows: Largest batch, in steps.
        stats: Receives the topics, the fields found and the number of steps read.
    """

    def __init__(self, path: Path, spec: LogSpec, chunk_rows: int, stats: LogStats) -> None:
        self.path = str(path)
        self._spec = spec
        self._chunk_rows = chunk_rows
        self._stats = stats
        self._limit = spec.record_size_limit
        self.topic = spec.topic or ""
        self._tolerance_ns = round(spec.align.tolerance * 1e9) if spec.align is not None else None
        self._topics = self._plan(spec)
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._decoders: dict[int, Callable[[bytes], Any]] = {}
        self._counts: dict[int, int] = {}
        self._wanted: dict[int, _Topic] = {}
        self._protobuf = ProtobufDecoderFactory()
        self._ros2 = Ros2DecoderFactory()
        self._file: IO[bytes] | None = None
        try:
            self._file = open(path, "rb")  # noqa: SIM115  (closed by close())
        except OSError as err:
            msg = f"Cannot read {self.path}: {err.strerror or err}"
            raise LogReadError(msg, file=self.path) from None

    def _plan(self, spec: LogSpec) -> dict[str, _Topic]:
        topics: dict[str, _Topic] = {self.topic: _Topic(self.topic, [], [])}
        for key in spec.source_keys():
            topic, path = split_reference(key)
            parse_path(path)
            entry = topics.setdefault(topic or self.topic, _Topic(topic or self.topic, [], []))
            entry.keys.append(key)
            entry.paths.append(path)
        return topics

    def __enter__(self) -> McapSource:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """Whether the file has been closed."""
        return self._file is None

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None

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

    def _check_open(self) -> IO[bytes]:
        if self._file is None:
            msg = f"the reader of {self.path} is closed"
            raise RuntimeError(msg)
        return self._file

    # ----------------------------------------------------------------------------------------
    # Steps
    # ----------------------------------------------------------------------------------------

    def batches(self) -> Iterator[RawBatch]:
        """Yield the raw batches of steps in log-time order."""
        file = self._check_open()
        self._check_topics_from_summary(file)
        step = self._topics[self.topic]
        others = [t for name, t in self._topics.items() if name != self.topic]
        keys = [k for t in [step, *others] for k in t.keys]
        latest: dict[str, tuple[int, tuple[Any, ...]]] = {}
        pending: list[tuple[int, int, tuple[Any, ...]]] = []
        rows: list[tuple[Any, ...]] = []
        numbers: list[int] = []
        times: list[int] = []

        def flush() -> None:
            for number, log_time, values in pending:
                row = values
                for other in others:
                    seen = latest.get(other.name)
                    if seen is not None and log_time - seen[0] <= (self._tolerance_ns or 0):
                        row = row + seen[1]
                    else:
                        row = row + (NOT_ALIGNED,) * len(other.keys)
                rows.append(row)
                numbers.append(number)
                times.append(log_time)
            pending.clear()

        def batch() -> RawBatch:
            n = min(len(rows), self._chunk_rows)
            columns = dict(zip(keys, (list(c) for c in zip(*rows[:n], strict=True)), strict=True))
            out = RawBatch(
                columns=columns,
                rows=np.array(numbers[:n], dtype=np.int64),
                time=np.array(times[:n], dtype=np.int64) / 1e9,
            )
            del rows[:n], numbers[:n], times[:n]
            return out

        for log_time, channel_id, payload in self._ordered():
            topic = self._wanted[channel_id]
            if pending and log_time > pending[-1][1]:
                flush()
                while len(rows) >= self._chunk_rows:
                    yield batch()
            topic.count += 1
            values = self._values(topic, channel_id, payload)
            if topic is step:
                self._stats.rows_read += 1
                pending.append((topic.count, log_time, values))
            else:
                latest[topic.name] = (log_time, values)
        flush()
        while rows:
            yield batch()
        self._stats.topics = self._topic_counts()
        self._check_topics_seen()

    def _values(self, topic: _Topic, channel_id: int, payload: bytes) -> tuple[Any, ...]:
        decoded = self._decode(topic, channel_id, payload)
        getter = topic.getter(channel_id, decoded)
        try:
            return getter(decoded)
        except (AttributeError, KeyError, IndexError, TypeError):
            raise self._field_error(topic, decoded) from None

    def _decode(self, topic: _Topic, channel_id: int, payload: bytes) -> Any:
        decoder = self._decoders.get(channel_id)
        if decoder is None:
            decoder = self._decoder_for(self._channels[channel_id])
            self._decoders[channel_id] = decoder
        try:
            decoded = decoder(payload)
        except (ValueError, DecodeError, McapError, struct.error, IndexError) as err:
            encoding = self._channels[channel_id].message_encoding
            msg = (
                f"Cannot read {self.path}: message {topic.count} on topic {topic.name!r} "
                f"cannot be decoded as {encoding}: {err}"
            )
            raise LogReadError(msg, file=self.path, topic=topic.name) from None
        if topic.name == self.topic and not self._stats.columns:
            self._stats.columns = field_names(decoded)
        return decoded

    def _decoder_for(self, channel: Channel) -> Callable[[bytes], Any]:
        schema = self._schemas.get(channel.schema_id)
        if channel.message_encoding == "json":
            return json.loads
        try:
            for factory in (self._protobuf, self._ros2):
                decoder = factory.decoder_for(channel.message_encoding, schema)
                if decoder is not None:
                    return decoder
        except (McapError, ValueError, TypeError) as err:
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

    def _field_error(self, topic: _Topic, decoded: Any) -> LogReadError:
        getters = [compile_path(p, mapping=isinstance(decoded, dict)) for p in topic.paths]
        for key, path, get in zip(topic.keys, topic.paths, getters, strict=True):
            try:
                get(decoded)
            except (AttributeError, KeyError, IndexError, TypeError):
                detail = describe_failure(decoded, path)
                msg = (
                    f"Cannot read {self.path}: message {topic.count} on topic {topic.name!r}, "
                    f"field {path!r}: {detail}"
                )
                return LogReadError(
                    msg, file=self.path, message_index=topic.count, topic=topic.name, field=key
                )
        msg = f"Cannot read {self.path}: message {topic.count} on topic {topic.name!r}"
        return LogReadError(msg, file=self.path, message_index=topic.count, topic=topic.name)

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
        if summary is None or not summary.channels:
            return
        present = {c.topic for c in summary.channels.values()}
        self._require_topics(present)

    def _check_topics_seen(self) -> None:
        self._require_topics({c.topic for c in self._channels.values()})

    def _require_topics(self, present: set[str]) -> None:
        missing = [t for t in self._topics if t not in present]
        if missing:
            names = "topic" if len(missing) == 1 else "topics"
            shown = missing[0] if len(missing) == 1 else missing
            msg = (
                f"Cannot read {self.path}: {names} {shown!r} not found; the file has topics "
                f"{sorted(present)!r}"
            )
            raise LogReadError(msg, file=self.path, missing=missing, found=sorted(present))

    def _topic_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for channel_id, n in self._counts.items():
            topic = self._channels[channel_id].topic
            counts[topic] = counts.get(topic, 0) + n
        return dict(sorted(counts.items()))

    # ----------------------------------------------------------------------------------------
    # Records, in log-time order
    # ----------------------------------------------------------------------------------------

    def _ordered(self) -> Iterator[Released]:
        """Messages of the wanted topics, in log-time order (ties in file order)."""
        buffer_time: list[int] = []
        buffer_channel: list[int] = []
        buffer_payload: list[bytes] = []
        last = -1

        def release(upto: int | None) -> list[Released]:
            nonlocal last
            if not buffer_time:
                return []
            t = np.array(buffer_time, dtype=np.uint64)
            order = np.argsort(t, kind="stable")
            cut = len(order) if upto is None else int(np.searchsorted(t[order], upto, "right"))
            out_index = order[:cut]
            if cut and int(t[out_index[0]]) < last:
                raise self._disorder(int(t[out_index[0]]), last)
            out = [(buffer_time[i], buffer_channel[i], buffer_payload[i]) for i in out_index]
            rest = np.sort(order[cut:])
            buffer_time[:] = [buffer_time[i] for i in rest]
            buffer_channel[:] = [buffer_channel[i] for i in rest]
            buffer_payload[:] = [buffer_payload[i] for i in rest]
            if out:
                last = out[-1][0]
            return out

        for start, messages in self._message_groups():
            yield from release(start)
            for log_time, channel_id, payload in messages:
                buffer_time.append(log_time)
                buffer_channel.append(channel_id)
                buffer_payload.append(payload)
        yield from release(None)

    def _disorder(self, found: int, last: int) -> LogReadError:
        msg = (
            f"Cannot read {self.path}: messages are not in log-time order across chunks: a "
            f"message at log time {found} ns comes after one at {last} ns was already read; "
            "re-record or sort the file (e.g. 'mcap sort')"
        )
        return LogReadError(msg, file=self.path, found=found, last=last)

    def _message_groups(self) -> Iterator[tuple[int, list[Released]]]:
        """``(first log time of the group, wanted messages)`` per chunk or loose message."""
        file = self._check_open()
        reader = StreamReader(
            file, emit_chunks=True, validate_crcs=True, record_size_limit=self._limit
        )
        try:
            for record in reader.records:
                if isinstance(record, Chunk):
                    yield record.message_start_time, self._chunk_messages(record)
                elif isinstance(record, Message):
                    self._counts[record.channel_id] = self._counts.get(record.channel_id, 0) + 1
                    self._known_channel(record.channel_id)
                    if record.channel_id in self._wanted:
                        loose = (record.log_time, record.channel_id, record.data)
                        yield record.log_time, [loose]
                elif isinstance(record, Schema):
                    self._schemas[record.id] = record
                elif isinstance(record, Channel):
                    self._add_channel(record)
        except RecordLengthLimitExceeded as err:
            msg = (
                f"Cannot read {self.path}: {err}; the record size limit is "
                f"log.record_size_limit = {self._limit} bytes"
            )
            raise LogReadError(msg, file=self.path, limit=self._limit) from None
        except (McapError, CRCValidationError, struct.error, ValueError, EOFError) as err:
            detail = str(err) or type(err).__name__
            msg = f"Cannot read {self.path}: the MCAP file is truncated or corrupt ({detail})"
            raise LogReadError(msg, file=self.path) from None

    def _add_channel(self, channel: Channel) -> None:
        self._channels[channel.id] = channel
        if channel.topic in self._topics:
            self._wanted[channel.id] = self._topics[channel.topic]

    def _known_channel(self, channel_id: int) -> None:
        if channel_id not in self._channels:
            msg = f"Cannot read {self.path}: a message refers to unknown channel {channel_id}"
            raise LogReadError(msg, file=self.path)

    def _chunk_messages(self, chunk: Chunk) -> list[Released]:
        if chunk.uncompressed_size > self._limit:
            msg = (
                f"Cannot read {self.path}: a chunk of {chunk.uncompressed_size} bytes "
                f"(uncompressed) exceeds the record size limit of {self._limit} bytes "
                "(log.record_size_limit)"
            )
            raise LogReadError(msg, file=self.path, limit=self._limit)
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(length)
        out: list[Released] = []
        wanted = self._wanted
        counts = self._counts
        unpack_record = _RECORD_HEADER.unpack_from
        unpack_message = _MESSAGE_HEADER.unpack_from
        pos = 0
        while pos < length:
            opcode, size = unpack_record(data, pos)
            body = pos + 9
            pos = body + size
            if pos > length:
                msg = f"a record in a chunk runs past the chunk's end ({pos} > {length} bytes)"
                raise McapError(msg)
            if opcode == _OP_MESSAGE:
                channel_id, _, log_time, _ = unpack_message(data, body)
                counts[channel_id] = counts.get(channel_id, 0) + 1
                if channel_id in wanted:
                    out.append((log_time, channel_id, data[body + 22 : pos]))
                elif channel_id not in self._channels:
                    self._known_channel(channel_id)
            elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
                record_stream = ReadDataStream(BytesIO(data[body:pos]))
                if opcode == _OP_SCHEMA:
                    schema = Schema.read(record_stream)
                    self._schemas[schema.id] = schema
                else:
                    self._add_channel(Channel.read(record_stream))
        return out
