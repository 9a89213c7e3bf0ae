"""Decoding MCAP messages and reading the requested fields out of them.

Decoders: ``json`` with :func:`json.loads`, ``protobuf`` with
``mcap_protobuf.decoder.DecoderFactory``, ``cdr`` (ROS 2, ``ros2msg`` schemas) with
``mcap_ros2.decoder.DecoderFactory``. A :class:`Topic` holds the keys read from one topic and
the getters, built from its first decoded message (dicts for JSON, objects otherwise).
"""

from __future__ import annotations

import json
import operator
import struct
from collections.abc import Callable
from typing import Any

from google.protobuf.message import DecodeError
from mcap.exceptions import McapError
from mcap.records import Channel, Schema
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from core.errors import LogReadError
from core.logs._paths import compile_path, describe_failure, field_names, parse_path
from core.logs.stats import LogStats

__all__ = ["FIELD_ERRORS", "Decoders", "Topic"]

DECODE_ERRORS = (ValueError, DecodeError, McapError, struct.error, IndexError)
FIELD_ERRORS = (AttributeError, KeyError, IndexError, TypeError)


class Topic:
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


class Decoders:
    """Decodes messages per channel, with one decoder per channel built on first use.

    Args:
        path: The file, for error messages.
        schemas: The file's Schema records by id (filled while the file is read).
        channels: The file's Channel records by id (filled while the file is read).
        step: The step topic, whose first message names the fields found in ``stats``.
        stats: Receives the field names of the step topic.
    """

    def __init__(
        self,
        path: str,
        schemas: dict[int, Schema],
        channels: dict[int, Channel],
        step: Topic,
        stats: LogStats,
    ) -> None:
        self.path = path
        self._schemas = schemas
        self._channels = channels
        self._step = step
        self._stats = stats
        self._decoders: dict[int, Callable[[bytes], Any]] = {}
        self._protobuf = ProtobufDecoderFactory()
        self._ros2 = Ros2DecoderFactory()

    def decode(self, topic: Topic, channel_id: int, payloads: list[bytes], first: int) -> list[Any]:
        """Decode messages of one channel of ``topic`` (``first``: 1-based index on the topic)."""
        decoder = self._decoders.get(channel_id)
        if decoder is None:
            decoder = self._decoder_for(self._channels[channel_id])
            self._decoders[channel_id] = decoder
        try:
            decoded = list(map(decoder, payloads))
        except DECODE_ERRORS as group_error:
            for i, payload in enumerate(payloads):
                try:
                    decoder(payload)
                except DECODE_ERRORS as err:
                    raise self._decode_error(topic, channel_id, first + i, err) from None
            raise self._decode_error(topic, channel_id, first, group_error) from None
        if decoded:
            self._check_kind(topic, decoded[0])
        return decoded

    def _decode_error(
        self, topic: Topic, channel_id: int, number: int, err: Exception
    ) -> LogReadError:
        encoding = self._channels[channel_id].message_encoding
        msg = (
            f"Cannot read {self.path}: message {number} on topic {topic.name!r} "
            f"cannot be decoded as {encoding}: {err}"
        )
        return LogReadError(msg, file=self.path, topic=topic.name, message_index=number)

    def _check_kind(self, topic: Topic, decoded: Any) -> None:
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

    def field_error(self, topic: Topic, decoded: Any, number: int) -> LogReadError:
        """The error for a message of ``topic`` that lacks one of the requested fields."""
        for key, path in zip(topic.keys, topic.paths, strict=True):
            try:
                compile_path(path, mapping=isinstance(decoded, dict))(decoded)
            except FIELD_ERRORS:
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
