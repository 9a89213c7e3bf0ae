"""Artifacts on storage named by a URL: the local data directory, or any fsspec filesystem.

``SIGMAQ_ARTIFACTS_URL`` names where artifacts live: unset, the data directory (the local
default, written by :mod:`service.atomic`); otherwise a local path or an fsspec URL —
``file:///shared/sigmaq`` on a shared volume, ``s3://bucket/prefix`` on an object store.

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

The numerics read npz and Parquet files from a path. On a remote store those are copies in a
read cache, ``<data_dir>/cache/<key>``. Artifacts are written once under ids that are never
reused, so a cached copy never goes stale; it is dropped with its resource (on this node; other
nodes drop theirs at their next start, and nothing reads a copy without a row).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import secrets
import shutil
from collections.abc import AsyncIterator, Iterator
from pathlib import Path
from typing import Any

import fsspec
import numpy as np
from fsspec.implementations.local import LocalFileSystem
from numpy.typing import NDArray

from service import atomic

__all__ = ["CACHE", "ArtifactStore"]

CACHE = "cache"
"""The read cache's folder in the data directory (used only when the store is remote)."""


class ArtifactStore:
    """Reads and writes artifacts by key (``"models/md_…/arrays.npz"``) under one root.

    Two stores are equal when they have the same URL and data directory (readers cache parsed
    artifacts per store).

    Args:
        url: An fsspec URL or a local path; ``None`` for ``data_dir``.
        data_dir: The local default, and the home of the read cache of a remote store.
    """

    def __init__(self, url: str | None, data_dir: Path) -> None:
        if url is None:
            url = str(data_dir)
        self.url = url
        self.data_dir = data_dir
        self.fs, root = fsspec.core.url_to_fs(url)
        self.root = root.rstrip("/")
        self.local = isinstance(self.fs, LocalFileSystem)
        self.cache = data_dir / CACHE

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ArtifactStore):
            return NotImplemented
        return (self.url, self.data_dir) == (other.url, other.data_dir)

    def __hash__(self) -> int:
        return hash((self.url, self.data_dir))

    def __repr__(self) -> str:
        return f"ArtifactStore({self.url!r})"

    def _full(self, key: str) -> str:
        parts = key.split("/")
        if not key or key.startswith("/") or any(p in ("", ".", "..") for p in parts):
            msg = f"an artifact key is a relative path without '.' or '..' parts, got {key!r}"
            raise ValueError(msg)
        return f"{self.root}/{key}"

    def _fresh(self) -> Any:
        # s3fs and others cache folder listings per process, and other processes write: a
        # listing or an existence check must ask the store, not the cache.
        self.fs.invalidate_cache()
        return self.fs

    def _temp_key(self, full: str) -> str:
        folder, _, name = full.rpartition("/")
        return f"{folder}/{atomic.TEMP_PREFIX}{secrets.token_hex(6)}-{name}"

    def _publish(self, full: str, upload: Any) -> None:
        # upload(tmp) puts the bytes under the temp key; mv publishes them.
        tmp = self._temp_key(full)
        try:
            upload(tmp)
            self.fs.mv(tmp, full)
        except BaseException:
            if self.fs.exists(tmp):
                self.fs.rm_file(tmp)
            raise

    def write_bytes(self, key: str, data: bytes) -> None:
        """Publish ``data`` under ``key`` atomically (see the module docstring)."""
        full = self._full(key)
        if self.local:
            atomic.write_bytes(Path(full), data)
            return
        self._publish(full, lambda tmp: self.fs.pipe_file(tmp, data))

    @contextlib.contextmanager
    def writing(self, key: str) -> Iterator[Path]:
        """Yield a local temp path; on a clean exit, publish its file under ``key`` atomically.

        For writers that want a file name (pyarrow, numpy, an upload's stream). On a remote
        store the file is then kept as the read cache's copy (the next reader is near). If the
        block raises, nothing is published and the temp file is removed.
        """
        full = self._full(key)
        if self.local:
            with atomic.atomic_path(Path(full)) as tmp:
                yield tmp
            return
        cached = self.cache / key
        with atomic.atomic_path(cached) as tmp:
            yield tmp
            self._publish(full, lambda temp_key: self.fs.put_file(str(tmp), temp_key))

    @contextlib.asynccontextmanager
    async def writing_async(self, key: str) -> AsyncIterator[Path]:
        """:meth:`writing` for a request handler: the publish runs in a worker thread.

        A put to an object store takes as long as the network needs for the whole file; the
        event loop keeps serving meanwhile.
        """
        stage = self.writing(key)
        tmp = stage.__enter__()
        try:
            yield tmp
        except BaseException as err:
            if not stage.__exit__(type(err), err, err.__traceback__):
                raise
        else:
            await asyncio.to_thread(stage.__exit__, None, None, None)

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
        with self.writing(key) as tmp, open(tmp, "xb") as fh:
            np.savez(fh, allow_pickle=False, **arrays)

    def read_bytes(self, key: str) -> bytes:
        """The artifact's bytes.

        Raises:
            FileNotFoundError: No artifact under ``key``.
        """
        data: bytes = self.fs.cat_file(self._full(key))
        return data

    def local_path(self, key: str) -> Path:
        """A local file with the artifact's bytes: the artifact itself, or its cached copy.

        Raises:
            FileNotFoundError: No artifact under ``key``.
        """
        full = self._full(key)
        if self.local:
            return Path(full)
        cached = self.cache / key
        if not cached.is_file():
            with atomic.atomic_path(cached) as tmp:
                self.fs.get_file(full, str(tmp))
        return cached

    def stamp(self, key: str) -> str:
        """What identifies the artifact's current bytes without reading them (for ETags).

        Raises:
            FileNotFoundError: No artifact under ``key``.
        """
        full = self._full(key)
        if self.local:
            stat = Path(full).stat()
            return f"{stat.st_size}:{stat.st_mtime_ns}"
        info = self._fresh().info(full)
        version = info.get("ETag") or info.get("LastModified") or info.get("mtime") or ""
        return f"{info['size']}:{version}"

    def exists(self, key: str) -> bool:
        """Whether an artifact is published under ``key``."""
        return bool(self._fresh().exists(self._full(key)))

    def names(self, prefix: str) -> list[str]:
        """The names directly under ``prefix`` (a folder), sorted; none if there is none."""
        full = self._full(prefix)
        if not self._fresh().isdir(full):
            return []
        return sorted(p.rstrip("/").rpartition("/")[2] for p in self.fs.ls(full, detail=False))

    def delete(self, prefix: str) -> None:
        """Remove every artifact under ``prefix`` (a folder or one key), and its cached copy."""
        full = self._full(prefix)
        if self._fresh().exists(full):
            self.fs.rm(full, recursive=True)
        if not self.local:
            cached = self.cache / prefix
            if cached.is_dir():
                shutil.rmtree(cached, ignore_errors=True)
            elif cached.exists():
                cached.unlink(missing_ok=True)

    def remove_temp_files(self) -> int:
        """Delete the temp keys that interrupted writes left (and the cache's); return how many."""
        if self.local:
            return atomic.remove_temp_files(Path(self.root))
        removed = atomic.remove_temp_files(self.cache) if self.cache.is_dir() else 0
        if not self._fresh().exists(self.root):
            return removed
        leftovers = [
            path
            for path in self.fs.find(self.root)
            if path.rpartition("/")[2].startswith(atomic.TEMP_PREFIX)
        ]
        for path in leftovers:
            self.fs.rm_file(path)
        return removed + len(leftovers)
