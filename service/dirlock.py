"""One server per data directory: an exclusive ``flock`` on ``<data_dir>/.lock``.

:func:`hold_data_dir` takes the lock before anything reads or writes the store (restart
recovery would otherwise fail the jobs of a live server and delete its uploads in progress) and
holds it until the server stops. The lock belongs to the open file, so the kernel releases it
when the process dies, kill -9 included: a stale lock file never blocks a restart. The file holds
the owner's pid, for the message a second server prints.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["LOCK_NAME", "DataDirInUse", "hold_data_dir"]

LOCK_NAME = ".lock"


class DataDirInUse(Exception):
    """Another process holds the data directory's lock."""


@contextmanager
def hold_data_dir(data_dir: Path) -> Iterator[None]:
    """Hold the exclusive lock on ``data_dir`` for the duration of the block.

    Raises:
        DataDirInUse: Another process holds it; nothing in ``data_dir`` has been changed (the
            lock file is opened without truncating it).
    """
    path = data_dir / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            msg = (
                f"data directory {str(data_dir)!r} is in use by another sigmaq server "
                f"(pid {owner}); stop it or choose another --data-dir"
            )
            raise DataDirInUse(msg) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield
    finally:
        os.close(fd)
