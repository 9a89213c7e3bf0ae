"""Artifacts on storage named by a URL: the local data directory, or any fsspec filesystem.

``SIGMAQ_ARTIFACTS_URL`` names where artifacts live: unset, the data directory (the local
default, written by :mod:`service.atomic`); otherwise an fsspec URL — ``file:///shared/sigmaq``
on a shared volume, ``s3://bucket/prefix`` on an object store, ``memory://`` in tests.

The guarantee is the local one: a reader sees no artifact or the complete one, never a part.

- Local paths and ``file://``: :mod:`service.atomic` (temp file beside the target, fsync,
  ``os.replace``, fsync of the directory).
- Any other filesystem: the bytes go to a temp key (:data:`~service.atomic.TEMP_PREFIX` in the
  same folder), then ``mv`` publishes them. Where the store has no rename (object stores),
  ``mv`` is a server-side copy then a delete of the temp key; a copy, like a single PUT, makes
  the object visible whole or not at all. What makes a resource *ready* is its database row,
  committed only after every artifact is published (:mod:`service.tasks`): that row is the
  commit marker, so an artifact without a row (a crash in between) is an orphan, never read.
  Temp keys a crash leaves behind are removed by :meth:`ArtifactStore.remove_temp_files`.
"""

from __future__ import annotations

import io
import json
import secrets
from pathlib import Path
from typing import Any

import fsspec
import numpy as np
from fsspec.implementations.local import LocalFileSystem
from numpy.typing import NDArray

from service import atomic

__all__ = ["ArtifactStore"]


class ArtifactStore:
    """Reads and writes artifacts by key (``"models/md_…/arrays.npz"``) under one root.

    Args:
        url: An fsspec URL or a local path; ``None`` for ``data_dir``.
        data_dir: The local default.
    """

    def __init__(self, url: str | None, data_dir: Path) -> None:
        if url is None:
            url = str(data_dir)
        self.url = url
        self.fs, root = fsspec.core.url_to_fs(url)
        self.root = root.rstrip("/")
        self.local = isinstance(self.fs, LocalFileSystem)

    def _full(self, key: str) -> str:
        parts = key.split("/")
        if not key or key.startswith("/") or any(p in ("", ".", "..") for p in parts):
            msg = f"an artifact key is a relative path without '.' or '..' parts, got {key!r}"
            raise ValueError(msg)
        return f"{self.root}/{key}"

    def write_bytes(self, key: str, data: bytes) -> None:
        """Publish ``data`` under ``key`` atomically (see the module docstring)."""
        full = self._full(key)
        if self.local:
            atomic.write_bytes(Path(full), data)
            return
        folder, _, name = full.rpartition("/")
        tmp = f"{folder}/{atomic.TEMP_PREFIX}{secrets.token_hex(6)}-{name}"
        try:
            self.fs.pipe_file(tmp, data)
            self.fs.mv(tmp, full)
        except BaseException:
            if self.fs.exists(tmp):
                self.fs.rm_file(tmp)
            raise

    def write_json(self, key: str, value: Any) -> None:
        """Publish ``value`` as compact JSON (sorted keys, NaN rejected), as service.atomic does."""
        text = json.dumps(value, sort_keys=True, allow_nan=False, separators=(",", ":"))
        self.write_bytes(key, text.encode())

    def write_npz(self, key: str, arrays: dict[str, NDArray[Any]]) -> None:
        """Publish ``arrays`` as an uncompressed ``.npz`` (object arrays refused: no pickle)."""
        for name, array in arrays.items():
            if np.asarray(array).dtype.hasobject:
                msg = f"array {name!r} has dtype object, which cannot be stored without pickle"
                raise TypeError(msg)
        buffer = io.BytesIO()
        np.savez(buffer, allow_pickle=False, **arrays)
        self.write_bytes(key, buffer.getvalue())

    def read_bytes(self, key: str) -> bytes:
        """The artifact's bytes.

        Raises:
            FileNotFoundError: No artifact under ``key``.
        """
        data: bytes = self.fs.cat_file(self._full(key))
        return data

    def exists(self, key: str) -> bool:
        """Whether an artifact is published under ``key``."""
        return bool(self.fs.exists(self._full(key)))

    def delete(self, prefix: str) -> None:
        """Remove every artifact under ``prefix`` (a resource's folder); nothing there is fine."""
        full = self._full(prefix)
        if self.fs.exists(full):
            self.fs.rm(full, recursive=True)

    def remove_temp_files(self) -> int:
        """Delete the temp keys that interrupted writes left; return how many."""
        if self.local:
            return atomic.remove_temp_files(Path(self.root))
        if not self.fs.exists(self.root):
            return 0
        leftovers = [
            path
            for path in self.fs.find(self.root)
            if path.rpartition("/")[2].startswith(atomic.TEMP_PREFIX)
        ]
        for path in leftovers:
            self.fs.rm_file(path)
        return len(leftovers)
