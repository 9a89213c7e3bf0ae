"""Atomic file writes: a temp file in the target's directory, fsync, then ``os.replace``.

A reader (or a restart after a crash) sees either the old file or the complete new one, never
a partial one. Temp files carry :data:`TEMP_PREFIX` so that start-up can remove the leftovers
of writes a crash interrupted (:func:`remove_temp_files`).
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "TEMP_PREFIX",
    "atomic_path",
    "atomic_write",
    "fsync_dir",
    "remove_temp_files",
    "write_bytes",
    "write_json",
    "write_npz",
]

TEMP_PREFIX = ".tmp-"


def fsync_dir(path: Path) -> None:
    """Flush a directory entry (a rename or a new file in ``path``) to stable storage."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temp path beside ``path``; on a clean exit, publish it as ``path`` atomically.

    For writers that want a file name (pyarrow, ``shutil``). If the block raises, the temp file
    is removed and ``path`` is left as it was.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f"{TEMP_PREFIX}{secrets.token_hex(6)}-{path.name}"
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    """Write ``path`` atomically; ``write`` receives the open temp file (binary)."""
    with atomic_path(path) as tmp, open(tmp, "xb") as fh:
        write(fh)
        fh.flush()


def write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""

    def write(fh: IO[bytes]) -> None:
        fh.write(data)

    atomic_write(path, write)


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` as compact UTF-8 JSON (sorted keys, NaN rejected) to ``path`` atomically."""
    text = json.dumps(value, sort_keys=True, allow_nan=False, separators=(",", ":"))
    write_bytes(path, text.encode())


def write_npz(path: Path, arrays: dict[str, NDArray[Any]]) -> None:
    """Write ``arrays`` as an uncompressed ``.npz`` to ``path`` atomically.

    Object arrays are refused (they would need pickle, which SigmaQ never uses; they are read
    back with ``allow_pickle=False``).
    """
    for name, array in arrays.items():
        if np.asarray(array).dtype.hasobject:
            msg = f"array {name!r} has dtype object, which cannot be stored without pickle"
            raise TypeError(msg)

    def write(fh: IO[bytes]) -> None:
        np.savez(fh, allow_pickle=False, **arrays)

    atomic_write(path, write)


def remove_temp_files(root: Path) -> int:
    """Delete every leftover temp file under ``root``; return how many were removed."""
    removed = 0
    for tmp in root.rglob(f"{TEMP_PREFIX}*"):
        if tmp.is_file():
            tmp.unlink(missing_ok=True)
            removed += 1
    return removed
