"""MCAP steps: decoded step messages into per-key columns, joined with other topics by log time.

Alignment: with ``align``, keys written ``"topic:path"`` come from the latest message on that
topic whose log time is at most ``tolerance`` seconds before (or equal to) the step's log time:
a backward as-of join, so no value comes from the step's future. A message with the same log
time as the step counts as before it, whatever the order in the file.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from core.logs._convert import RawBatch
from core.logs._mcap_decode import FIELD_ERRORS
from core.logs._mcap_order import Released
from core.logs._values import NOT_ALIGNED

if TYPE_CHECKING:
    from core.logs._mcap import McapSource

__all__ = ["Steps"]

# Steps are decoded and their fields extracted in groups of this many messages: large enough
# for the per-group overhead to vanish, small enough that the decoded objects stay small.
_GROUP = 4096
# Raw values wait in Python lists (about 40 bytes per value) until a batch is converted, so a
# batch holds at most this many steps whatever chunk_rows says: chunks are "at most
# chunk_rows" rows, and memory stays near 30 MB instead of growing to chunk_rows steps.
_MAX_BATCH = 1 << 16


class Steps:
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

    def add_group(self, group: Released) -> None:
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

    def add_aligned(self, group: Released) -> None:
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
                except FIELD_ERRORS:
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
        except FIELD_ERRORS:
            # Find the first message that lacks a field, to name it.
            for i, message in enumerate(messages):
                try:
                    step.row(message)
                except FIELD_ERRORS:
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
