"""MCAP source: one message per step, optionally joined with other topics by log time.

The file is read in layers: :mod:`core.logs._mcap_records` (the record loop),
:mod:`core.logs._mcap_order` (the log-time merge of overlapping chunks),
:mod:`core.logs._mcap_decode` (decoding and field getters) and :mod:`core.logs._mcap_steps`
(steps into columns, and the alignment of other topics). This module ties them together and
checks the requested topics.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import SeekingReader

from core.errors import LogReadError
from core.logs._convert import RawBatch
from core.logs._file import FileSource
from core.logs._mcap_decode import Decoders, Topic
from core.logs._mcap_order import ordered
from core.logs._mcap_records import McapRecords
from core.logs._mcap_steps import Steps
from core.logs._values import UNALIGNED
from core.logs.stats import LogStats
from core.spec import LogSpec, split_reference

__all__ = ["McapSource"]

_LOG_TIME = "log time"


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
        self._step = Topic(self.topic)
        self._topics: dict[str, Topic] = {self.topic: self._step}
        for key in spec.source_keys():
            topic, path_in_topic = split_reference(key)
            name = topic or self.topic
            self._topics.setdefault(name, Topic(name)).add(key, path_in_topic)
        self._others = [t for name, t in self._topics.items() if name != self.topic]
        self._records: McapRecords | None = None
        self._decoders: Decoders | None = None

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
        records = McapRecords(file, self.path, self._limit, self._topics)
        self._records = records
        self._decoders = Decoders(
            self.path, records.schemas, records.channels, self._step, self._stats
        )
        steps = Steps(self)
        for group in ordered(records.message_groups(), self.path):
            if not self._others:
                steps.add_group(group)
            else:
                steps.add_aligned(group)
            yield from steps.batches(final=False)
        steps.flush_pending()
        yield from steps.batches(final=True)
        self._stats.topics = records.topic_counts()
        self._require_topics({c.topic for c in records.channels.values()})

    def decode(self, topic: Topic, channel_id: int, payloads: list[bytes], first: int) -> list[Any]:
        """Decode messages of one channel of ``topic`` (``first``: 1-based index on the topic)."""
        return self._reading()[1].decode(topic, channel_id, payloads, first)

    def field_error(self, topic: Topic, decoded: Any, number: int) -> LogReadError:
        """The error for a message of ``topic`` that lacks one of the requested fields."""
        return self._reading()[1].field_error(topic, decoded, number)

    def topic_of(self, channel_id: int) -> Topic:
        """The requested topic that a wanted channel belongs to."""
        topic: Topic = self._reading()[0].wanted[channel_id]
        return topic

    def _reading(self) -> tuple[McapRecords, Decoders]:
        if self._records is None or self._decoders is None:
            msg = "the MCAP source is not being read (call batches() first)"
            raise RuntimeError(msg)
        return self._records, self._decoders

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

    @property
    def step_topic(self) -> Topic:
        """The topic whose messages are the steps."""
        return self._step

    @property
    def other_topics(self) -> list[Topic]:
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
