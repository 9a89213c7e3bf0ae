"""Where artifacts live in the data directory, and start-up housekeeping.

Layout (one directory per resource, named by its random id; client file names are never used):

    <data_dir>/sigmaq.sqlite3                  metadata (service.store)
    <data_dir>/datasets/<ds_id>/source         the upload, byte for byte
    <data_dir>/datasets/<ds_id>/table.parquet  the canonical transition table
    <data_dir>/datasets/<ds_id>/parts/<jb_id>/ an appended part (source, table.parquet),
                                               named by the job that parses it
    <data_dir>/models/<md_id>/arrays.npz       the fitted model's arrays (no pickle)
    <data_dir>/models/<md_id>/metadata.json    the fitted model's metadata
    <data_dir>/policies/<po_id>/report.json    the solve report
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from service.atomic import remove_temp_files
from service.resources import KINDS, Kind

__all__ = [
    "ARRAYS",
    "METADATA",
    "REPORT",
    "SOURCE",
    "TABLE",
    "part_dir",
    "remove_orphans",
    "resource_dir",
]

SOURCE = "source"
TABLE = "table.parquet"
ARRAYS = "arrays.npz"
METADATA = "metadata.json"
REPORT = "report.json"

_HEX_ID = re.compile(r"^([a-z]{2})_[0-9a-f]{16}$")
_JOB_ID = re.compile(r"^jb_[0-9a-f]{16}$")


def resource_dir(data_dir: Path, kind: Kind, resource_id: str) -> Path:
    """The directory of one resource's artifacts.

    Raises:
        ValueError: ``resource_id`` is not an id SigmaQ makes (never a path from a client).
    """
    spec = KINDS[kind]
    match = _HEX_ID.match(resource_id)
    if match is None or match[1] != spec.prefix:
        msg = f"{kind} id must look like '{spec.prefix}_' + 16 hex digits, got {resource_id!r}"
        raise ValueError(msg)
    return data_dir / spec.plural / resource_id


def part_dir(data_dir: Path, dataset_id: str, job_id: str) -> Path:
    """The directory of the part of dataset ``dataset_id`` that job ``job_id`` parses.

    Raises:
        ValueError: An id SigmaQ does not make (never a path from a client).
    """
    if _JOB_ID.match(job_id) is None:
        msg = f"job id must look like 'jb_' + 16 hex digits, got {job_id!r}"
        raise ValueError(msg)
    return resource_dir(data_dir, "dataset", dataset_id) / "parts" / job_id


def remove_orphans(data_dir: Path, known_ids: set[str]) -> int:
    """Delete leftover temp files, resource and part directories without a row; the count.

    A directory without a row is what a crash leaves between writing artifacts and committing
    the row (or during a delete), so it holds nothing that was acknowledged.
    """
    removed = remove_temp_files(data_dir)
    for sub in (k.plural for k in KINDS.values()):
        parent = data_dir / sub
        if not parent.is_dir():
            continue
        for entry in parent.iterdir():
            if entry.is_dir() and entry.name not in known_ids:
                shutil.rmtree(entry, ignore_errors=True)
                removed += 1
            elif (entry / "parts").is_dir():
                # An append that crashed between its upload and its row left a part directory.
                for part in (entry / "parts").iterdir():
                    if part.name not in known_ids:
                        shutil.rmtree(part, ignore_errors=True)
                        removed += 1
    return removed
