"""The MCAP record loop: Schema, Channel, Chunk and Message records up to the footer.

Reading uses the official ``mcap`` package for the file structure: its magic check, its record
classes and :func:`mcap.stream_reader.get_chunk_data_stream` for decompression (zstd, lz4) and
the chunk CRC. Two steps are done here instead, for speed (profile: bench/README.md,
"Ingest"): the record loop is a plain ``read(9)`` per record that applies
``record_size_limit`` to every record and *skips* index records by length (``StreamReader``
parses every Message Index entry), and Message records inside a decompressed chunk are split
with one ``struct.unpack_from`` each.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from io import BytesIO
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream, read_magic

from core.errors import LogReadError
from core.logs._mcap_order import Released

__all__ = ["McapRecords"]

_RECORD_HEADER = struct.Struct("<BQ")
# A Message record's header: opcode, length, channel id, sequence, log time, publish time.
_MESSAGE_RECORD = struct.Struct("<BQHIQQ")
_MESSAGE_DATA_OFFSET = _MESSAGE_RECORD.size - _RECORD_HEADER.size
_OP_MESSAGE = int(Opcode.MESSAGE)


class Truncated(Exception):
    """The file ended inside a record or before its footer."""


class McapRecords:
    """The wanted messages of an MCAP file, per chunk, and the file's schemas and channels.

    Args:
        file: The open file.
        path: The file's path, for error messages.
        limit: ``record_size_limit`` in bytes, applied to every record and chunk.
        topics: The requested topics; a channel on one of them is *wanted*.

    Attributes:
        schemas: Schema records by id, as read so far.
        channels: Channel records by id, as read so far.
        counts: Messages per channel id, as read so far.
        wanted: The requested topic of each wanted channel id.
    """

    def __init__(self, file: IO[bytes], path: str, limit: int, topics: dict[str, Any]) -> None:
        self._file = file
        self.path = path
        self._limit = limit
        self._topics = topics
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.counts: dict[int, int] = {}
        self.wanted: dict[int, Any] = {}

    def topic_counts(self) -> dict[str, int]:
        """Messages per topic name, sorted by name."""
        counts: dict[str, int] = {}
        for channel_id, n in self.counts.items():
            topic = self.channels[channel_id].topic
            counts[topic] = counts.get(topic, 0) + n
        return dict(sorted(counts.items()))

    def message_groups(self) -> Iterator[tuple[int, Released]]:
        """``(first log time, wanted messages)`` per chunk or loose message, in file order."""
        try:
            for record in self._records():
                if isinstance(record, Chunk):
                    yield record.message_start_time, self._chunk_messages(record)
                elif isinstance(record, Message):
                    self._count_message(record.channel_id)
                    if record.channel_id in self.wanted:
                        loose = Released([record.log_time], [record.channel_id], [record.data])
                        yield record.log_time, loose
                elif isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self._add_channel(record)
        except Truncated as err:
            msg = f"Cannot read {self.path}: the MCAP file is truncated ({err})"
            raise LogReadError(msg, file=self.path) from None
        except (McapError, CRCValidationError, struct.error, ValueError, EOFError) as err:
            detail = str(err) or type(err).__name__
            msg = f"Cannot read {self.path}: the MCAP file is corrupt ({detail})"
            raise LogReadError(msg, file=self.path) from None

    def _records(self) -> Iterator[Schema | Channel | Chunk | Message]:
        """Schema, Channel, Chunk and loose Message records up to the footer."""
        file = self._file
        file.seek(0)
        if not file.read(1):
            msg = "it is empty"
            raise Truncated(msg)
        file.seek(0)
        read_magic(ReadDataStream(file))
        while True:
            head = file.read(9)
            if len(head) < 9:
                msg = "it ends before its footer"
                raise Truncated(msg)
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
                raise Truncated(msg)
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
        self.counts[channel_id] = self.counts.get(channel_id, 0) + 1
        if channel_id not in self.channels:
            msg = f"a message refers to channel {channel_id}, which has no Channel record"
            raise McapError(msg)

    def _add_channel(self, channel: Channel) -> None:
        self.channels[channel.id] = channel
        self.counts.setdefault(channel.id, 0)
        if channel.topic in self._topics:
            self.wanted[channel.id] = self._topics[channel.topic]

    def _chunk_messages(self, chunk: Chunk) -> Released:
        if chunk.uncompressed_size > self._limit:
            msg = (
                f"Cannot read {self.path}: a chunk of {chunk.uncompressed_size} bytes "
                f"(uncompressed) exceeds the record size limit of {self._limit} bytes "
                "(log.record_size_limit)"
            )
            raise LogReadError(msg, file=self.path, limit=self._limit)
        stream, length = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(length)
        out = Released([], [], [])
        wanted = self.wanted
        counts = self.counts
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
                    self.schemas[schema.id] = schema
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
