"""MCAP messages in log-time order: the merge of overlapping chunks.

Messages are processed in log-time order (ties in file order). A message is released once a
later chunk starts after it (each chunk record states its first log time), so overlapping
chunks are merged while memory holds only the chunks that overlap. A file whose chunks are so
far out of order that a released message is followed by an earlier one is rejected rather
than silently processed out of order.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from core.errors import LogReadError

__all__ = ["Released", "ordered"]


def ordered(groups: Iterator[tuple[int, Released]], path: str) -> Iterator[Released]:
    """Groups of messages, together in log-time order (ties in file order).

    Args:
        groups: ``(first log time, messages)`` per chunk or loose message, in file order.
        path: The file, for error messages.

    Raises:
        LogReadError: A message comes before one already released.
    """
    buffer = Released([], [], [])
    last = -1
    for start, group in groups:
        if buffer.times:
            out, buffer = buffer.split(start)
            if out.times:
                if out.times[0] < last:
                    raise _disorder(path, out.times[0], last)
                last = out.times[-1]
                yield out
        buffer.extend(group)
    if buffer.times:
        out, _ = buffer.split(None)
        if out.times[0] < last:
            raise _disorder(path, out.times[0], last)
        yield out


def _disorder(path: str, found: int, last: int) -> LogReadError:
    msg = (
        f"Cannot read {path}: messages are not in log-time order across chunks: a "
        f"message at log time {found} ns comes after one at {last} ns was already read; "
        "re-record or sort the file (e.g. 'mcap sort')"
    )
    return LogReadError(msg, file=path, found=found, last=last)


class Released:
    """Messages as three parallel lists: log times (ns), channel ids, payloads."""

    def __init__(self, times: list[int], channels: list[int], payloads: list[bytes]) -> None:
        self.times = times
        self.channels = channels
        self.payloads = payloads

    def extend(self, other: Released) -> None:
        self.times.extend(other.times)
        self.channels.extend(other.channels)
        self.payloads.extend(other.payloads)

    def split(self, upto: int | None) -> tuple[Released, Released]:
        """``(messages with log time ≤ upto in log-time order, the rest in file order)``."""
        t = np.array(self.times, dtype=np.uint64)
        if t.size > 1 and bool(np.all(t[1:] >= t[:-1])):
            cut = t.size if upto is None else int(np.searchsorted(t, upto, "right"))
            head = Released(self.times[:cut], self.channels[:cut], self.payloads[:cut])
            tail = Released(self.times[cut:], self.channels[cut:], self.payloads[cut:])
            return head, tail
        order = np.argsort(t, kind="stable")
        cut = t.size if upto is None else int(np.searchsorted(t[order], upto, "right"))
        return self._take(order[:cut]), self._take(np.sort(order[cut:]))

    def _take(self, index: Any) -> Released:
        return Released(
            [self.times[i] for i in index],
            [self.channels[i] for i in index],
            [self.payloads[i] for i in index],
        )
