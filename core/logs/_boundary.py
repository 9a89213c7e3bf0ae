"""The user-data boundary: any failure while parsing a log file becomes a :class:`LogReadError`.

The readers call third-party parsers (pyarrow, zstandard, lz4, mcap, protobuf, the ROS 2
message parser, json) on bytes the user sent. Those libraries raise whatever they raise, and a
list of expected exception classes goes stale with every new library version (issue 12: a
``ZstdError`` and an ``InvalidResourceName`` became 500s). So the parsing step is wrapped once:
every ``Exception`` raised inside it is bad input, except our own :class:`CoreError` (already
worded) and :class:`MemoryError` (the server's problem, not the file's). The numerics that run
on the parsed table stay outside the boundary, so a bug there is still a 500.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from core.errors import CoreError, LogReadError

__all__ = ["guarded", "is_data_error", "user_data"]

T = TypeVar("T")


def is_data_error(err: BaseException) -> bool:
    """Whether ``err``, raised while parsing user data, is the data's fault (a bad file)."""
    return isinstance(err, Exception) and not isinstance(err, CoreError | MemoryError)


def _detail(err: BaseException) -> str:
    text = str(err).strip() or "no details"
    return f"{type(err).__name__}: {text}"


@contextmanager
def user_data(path: str, where: Callable[[], str]) -> Iterator[None]:
    """Translate a failure of the parsing step inside the block into a :class:`LogReadError`.

    Args:
        path: The file, named in the message.
        where: Called after the failure: the place in the file (``"data row 7"``,
            ``"the record at byte 4096"``, ...), named in the message.

    Raises:
        LogReadError: Any ``Exception`` except ``CoreError`` and ``MemoryError`` raised in the
            block, with the original exception chained as its cause.
    """
    try:
        yield
    except Exception as err:
        if not is_data_error(err):
            raise
        place = where()
        msg = f"Cannot read {path}: {place}: {_detail(err)}"
        raise LogReadError(msg, file=path, position=place, cause=type(err).__name__) from err


def guarded(path: str, items: Iterator[T], where: Callable[[], str]) -> Iterator[T]:
    """``items``, with each step of the iteration inside :func:`user_data`."""
    while True:
        with user_data(path, where):
            try:
                item = next(items)
            except StopIteration:
                return
        yield item
