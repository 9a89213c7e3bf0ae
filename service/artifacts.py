"""Where artifacts live in the data directory, and start-up housekeeping.

Layout (one directory per resource, named by its random id; client file names are never used):

    <data_dir>/sigmaq.sqlite3                  metadata (service.store)
    <data_dir>/datasets/<ds_id>/source         the upload, byte for byte
    <data_dir>/datasets/<ds_id>/table.parquet  the canonical transition table
    <data_dir>/models/<md_id>/arrays.npz       the fitted model's arrays (no pickle)
    <data_dir>/models/<md_id>/metadata.json    the fitted model's metadata
    <data_dir>/policies/<po_id>/report.json    the solve report
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from service.atomic import remove_temp_files
from service.store import Kind

__all__ = [
    "ARRAYS",
    "METADATA",
    "REPORT",
    "SOURCE",
    "TABLE",
    "remove_orphans",
    "resource_dir",
]

SOURCE = "source"
TABLE = "table.parquet"
ARRAYS = "arrays.npz"
METADATA = "metadata.json"
REPORT = "report.json"

_DIRS: dict[str, str] = {"dataset": "datasets", "model": "models", "policy": "policies"}
_ID = re.compile(r"^(ds|md|po)_[0-9a-f]{16}$")


def resource_dir(data_dir: Path, kind: Kind, resource_id: str) -> Path:
    """The directory of one resource's artifacts.

    Raises:
        ValueError: ``resource_id`` is not an id SigmaQ makes (never a path from a client).
    """
    if not _ID.match(resource_id):
        msg = f"resource id must look like 'ds_' + 16 hex digits, got {resource_id!r}"
        raise ValueError(msg)
    return data_dir / _DIRS[kind] / resource_id


def remove_orphans(data_dir: Path, known_ids: set[str]) -> int:
    """Delete leftover temp files and resource directories without a row; return the count.

    A directory without a row is what a crash leaves between writing artifacts and committing
    the row (or during a delete), so it holds nothing that was acknowledged.
    """
    removed = remove_temp_files(data_dir)
    for sub in _DIRS.values():
        parent = data_dir / sub
        if not parent.is_dir():
            continue
        for entry in parent.iterdir():
            if entry.is_dir() and entry.name not in known_ids:
                shutil.rmtree(entry, ignore_errors=True)
                removed += 1
    return removed
