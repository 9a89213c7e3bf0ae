"""Where artifacts live in the artifact store, and start-up housekeeping.

Layout (one folder per resource, named by its random id; client file names are never used),
in the data directory by default, else under ``SIGMAQ_ARTIFACTS_URL``
(:class:`~service.artifact_store.ArtifactStore`) with the same keys:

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

from service.artifact_store import ArtifactStore
from service.resources import KINDS, Kind

__all__ = [
    "ARRAYS",
    "METADATA",
    "REPORT",
    "SOURCE",
    "TABLE",
    "part_key",
    "remove_orphans",
    "resource_key",
]

SOURCE = "source"
TABLE = "table.parquet"
ARRAYS = "arrays.npz"
METADATA = "metadata.json"
REPORT = "report.json"

_HEX_ID = re.compile(r"^([a-z]{2})_[0-9a-f]{16}$")
_JOB_ID = re.compile(r"^jb_[0-9a-f]{16}$")


def resource_key(kind: Kind, resource_id: str, name: str | None = None) -> str:
    """The store key of one resource's folder (``"models/md_…"``), or of its file ``name``.

    Raises:
        ValueError: ``resource_id`` is not an id SigmaQ makes (never a path from a client).
    """
    spec = KINDS[kind]
    match = _HEX_ID.match(resource_id)
    if match is None or match[1] != spec.prefix:
        msg = f"{kind} id must look like '{spec.prefix}_' + 16 hex digits, got {resource_id!r}"
        raise ValueError(msg)
    folder = f"{spec.plural}/{resource_id}"
    return folder if name is None else f"{folder}/{name}"


def part_key(dataset_id: str, job_id: str, name: str | None = None) -> str:
    """The store key of the part of dataset ``dataset_id`` that job ``job_id`` parses.

    Raises:
        ValueError: An id SigmaQ does not make (never a path from a client).
    """
    if _JOB_ID.match(job_id) is None:
        msg = f"job id must look like 'jb_' + 16 hex digits, got {job_id!r}"
        raise ValueError(msg)
    folder = f"{resource_key('dataset', dataset_id)}/parts/{job_id}"
    return folder if name is None else f"{folder}/{name}"


def remove_orphans(artifacts: ArtifactStore, known_ids: set[str]) -> int:
    """Delete leftover temp files, resource and part folders without a row; return the count.

    A folder without a row is what a crash leaves between writing artifacts and committing
    the row (or during a delete), so it holds nothing that was acknowledged. On a remote store
    the read cache's copies without a row go too.
    """
    removed = artifacts.remove_temp_files()
    for sub in (k.plural for k in KINDS.values()):
        for name in artifacts.names(sub):
            if name not in known_ids:
                artifacts.delete(f"{sub}/{name}")
                removed += 1
            else:
                # An append that crashed between its upload and its row left a part folder.
                for part in artifacts.names(f"{sub}/{name}/parts"):
                    if part not in known_ids:
                        artifacts.delete(f"{sub}/{name}/parts/{part}")
                        removed += 1
        parent = artifacts.cache / sub
        for entry in parent.iterdir() if not artifacts.local and parent.is_dir() else ():
            if entry.name not in known_ids:
                shutil.rmtree(entry, ignore_errors=True)
    return removed
