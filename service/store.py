"""Metadata persistence: SQLite in WAL mode (stdlib ``sqlite3``), safe across processes.

Two tables. ``resources`` holds datasets, models and policies (``kind``), each with the id of
the resource it was made from (``parent_id``: a model's dataset, a policy's model) and of the
job that produces its artifacts. ``jobs`` holds the job rows that workers update with their
progress. JSON columns hold the request and the summary as the API shows them.

Reads go through one persistent connection per thread and process (see :meth:`Store._reader`);
every write opens its own short connection and transaction. A :class:`Store` can therefore be
shared by threads and re-created in worker processes from the database path alone.
``busy_timeout`` lets writers of several processes wait for each other instead of failing.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import sqlite3
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

from service.resources import JOB_PREFIX, KINDS, JobKind, JobStatus, Kind, ResourceStatus

__all__ = [
    "SCHEMA_VERSION",
    "TERMINAL",
    "JobKind",
    "JobRow",
    "JobStatus",
    "Kind",
    "ResourceRow",
    "ResourceStatus",
    "Store",
    "new_id",
    "utc_now",
]

SCHEMA_VERSION = 1

TERMINAL: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})

_SCHEMA = """
CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS resources (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    created_at TEXT NOT NULL,
    status TEXT NOT NULL,
    parent_id TEXT REFERENCES resources(id),
    job_id TEXT,
    request TEXT NOT NULL,
    summary TEXT,
    error TEXT
);
CREATE INDEX IF NOT EXISTS resources_kind ON resources(kind, created_at);
CREATE INDEX IF NOT EXISTS resources_parent ON resources(parent_id);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    target_id TEXT NOT NULL,
    created_at TEXT NOT NULL,
    status TEXT NOT NULL,
    progress REAL NOT NULL DEFAULT 0,
    iteration INTEGER,
    residual REAL,
    error TEXT,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    started_at TEXT,
    finished_at TEXT
);
CREATE INDEX IF NOT EXISTS jobs_created ON jobs(created_at);
"""


def new_id(kind: Kind | Literal["job"]) -> str:
    """A fresh random id with the kind's prefix, e.g. ``ds_3f9a0c2e1b7d4a65``."""
    prefix = JOB_PREFIX if kind == "job" else KINDS[kind].prefix
    return f"{prefix}_{secrets.token_hex(8)}"


def utc_now() -> str:
    """The current time as an ISO 8601 UTC string with microseconds (sorts as text)."""
    return datetime.now(UTC).isoformat(timespec="microseconds")


@dataclass(frozen=True)
class ResourceRow:
    """One dataset, model or policy.

    Attributes:
        id: Random id with prefix ``ds_``, ``md_`` or ``po_``.
        kind: ``dataset``, ``model`` or ``policy``.
        created_at: ISO 8601 UTC.
        status: ``processing`` while its job runs, then ``ready`` or ``failed``.
        parent_id: The dataset of a model, the model of a policy; None for datasets.
        job_id: The job that produced (or produces) the artifacts, if any.
        request: The validated request (JSON object).
        summary: What the artifacts hold (JSON object), once ready.
        error: A problem object (RFC 9457 members) when failed.
    """

    id: str
    kind: Kind
    created_at: str
    status: ResourceStatus
    parent_id: str | None
    job_id: str | None
    request: dict[str, Any]
    summary: dict[str, Any] | None = None
    error: dict[str, Any] | None = None


@dataclass(frozen=True)
class JobRow:
    """One job: the work that turns a resource from ``processing`` into ``ready``.

    Attributes:
        id: Random id with prefix ``jb_``.
        kind: ``ingest``, ``fit`` or ``solve``.
        target_id: The resource the job produces.
        created_at: ISO 8601 UTC.
        status: ``queued``, ``running``, ``succeeded``, ``failed`` or ``cancelled``.
        progress: Fraction done, in [0, 1].
        iteration: Solver iteration (solves only).
        residual: Solver residual of the last iteration (solves only).
        error: A problem object (RFC 9457 members) when failed or cancelled.
        cancel_requested: Whether cancellation was asked for.
        started_at: When a worker picked it up.
        finished_at: When it reached a terminal status.
    """

    id: str
    kind: JobKind
    target_id: str
    created_at: str
    status: JobStatus
    progress: float = 0.0
    iteration: int | None = None
    residual: float | None = None
    error: dict[str, Any] | None = None
    cancel_requested: bool = False
    started_at: str | None = None
    finished_at: str | None = None


def _dumps(value: dict[str, Any] | None) -> str | None:
    return None if value is None else json.dumps(value, sort_keys=True, allow_nan=False)


def _loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def _resource(row: sqlite3.Row) -> ResourceRow:
    return ResourceRow(
        id=row["id"],
        kind=row["kind"],
        created_at=row["created_at"],
        status=row["status"],
        parent_id=row["parent_id"],
        job_id=row["job_id"],
        request=json.loads(row["request"]),
        summary=_loads(row["summary"]),
        error=_loads(row["error"]),
    )


def _job(row: sqlite3.Row) -> JobRow:
    return JobRow(
        id=row["id"],
        kind=row["kind"],
        target_id=row["target_id"],
        created_at=row["created_at"],
        status=row["status"],
        progress=row["progress"],
        iteration=row["iteration"],
        residual=row["residual"],
        error=_loads(row["error"]),
        cancel_requested=bool(row["cancel_requested"]),
        started_at=row["started_at"],
        finished_at=row["finished_at"],
    )


# Read connections a forked child inherited from its parent. SQLite says never to carry a
# connection across fork(); the child never uses one, and keeps the forking thread's one
# referenced instead of closing it, since a close is also a use (it may checkpoint the WAL).
# CPython itself drops the parent's other threads' thread-locals in the child; closing those
# cannot delete the WAL while the parent keeps its own connection open (tried: the child
# does not get the exclusive lock that a last connection's cleanup needs).
_INHERITED: list[sqlite3.Connection] = []


def _open(path: Path) -> sqlite3.Connection:
    # isolation_level=None is autocommit: a statement outside BEGIN is its own transaction.
    conn = sqlite3.connect(path, timeout=30.0, isolation_level=None)
    conn.row_factory = sqlite3.Row
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute("PRAGMA busy_timeout = 30000")
    # Per connection: with synchronous=FULL every commit is on disk before it is
    # acknowledged, also in WAL mode.
    conn.execute("PRAGMA synchronous = FULL")
    return conn


def _file_id(path: Path) -> tuple[int, int] | None:
    """(device, inode) of the database file, None if there is none at ``path``."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino


class Store:
    """SQLite metadata store at ``path`` (call :meth:`initialize` once per process start)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._local = threading.local()

    @contextlib.contextmanager
    def _connect(self) -> Iterator[sqlite3.Connection]:
        conn = _open(self.path)
        try:
            yield conn
        finally:
            conn.close()

    def _reader(self) -> sqlite3.Connection:
        """This thread's read connection, opened on first use with the same PRAGMAs.

        Opening a connection costs far more than a one-row read on an open one, and healthz
        and act each read a row (figures: bench/README.md, "Service benchmarks"). Correctness
        holds because the
        connection is in autocommit mode and every read runs its statements to completion
        (:meth:`_read`), so it never holds a transaction between calls: in WAL mode each read
        is a new read transaction and sees every write committed before it, by any
        connection or process. ``query_only`` makes a write through it fail instead of
        leaving a write transaction open.

        The connection is reopened when the process is not the one that opened it (a forked
        child must not use its parent's connection, see ``_INHERITED``) and when the file
        at ``path`` is no longer the one it opened (deleted, or replaced by a new database):
        an open connection would otherwise keep reading the unlinked file.
        """
        local = self._local
        conn: sqlite3.Connection | None = getattr(local, "conn", None)
        pid = os.getpid()
        file_id = _file_id(self.path)
        if conn is not None:
            if local.pid == pid and local.file_id == file_id and file_id is not None:
                return conn
            if local.pid != pid:
                _INHERITED.append(conn)
            else:
                conn.close()
            local.conn = None
        conn = _open(self.path)
        conn.execute("PRAGMA query_only = ON")
        local.conn, local.pid, local.file_id = conn, pid, _file_id(self.path)
        return conn

    def _read(self, sql: str, params: tuple[Any, ...] = ()) -> list[sqlite3.Row]:
        """Every row of one query on this thread's read connection.

        ``fetchall`` steps the statement to its end, which resets it and ends its read
        transaction: a half-read cursor would keep a WAL snapshot (and block checkpoints).
        """
        return self._reader().execute(sql, params).fetchall()

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._connect() as conn:
            # IMMEDIATE takes the write lock up front, so that read-then-write sequences
            # (status transitions) cannot interleave with another writer.
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def initialize(self) -> None:
        """Create the schema if needed, switch to WAL, and check the schema version.

        Raises:
            RuntimeError: The database was written by a newer SigmaQ (unknown schema).
        """
        with self._connect() as conn:
            # WAL (persistent in the file) lets readers (the API) run while a worker writes.
            conn.execute("PRAGMA journal_mode = WAL")
            # Every statement is CREATE ... IF NOT EXISTS, so running it again is harmless.
            conn.executescript(_SCHEMA)
        with self._transaction() as conn:
            row = conn.execute("SELECT version FROM schema_version").fetchone()
            if row is None:
                conn.execute("INSERT INTO schema_version (version) VALUES (?)", (SCHEMA_VERSION,))
            elif row["version"] != SCHEMA_VERSION:
                msg = (
                    f"database {str(self.path)!r} has schema version {row['version']}, "
                    f"this SigmaQ expects {SCHEMA_VERSION}"
                )
                raise RuntimeError(msg)

    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        return int(self._read("SELECT version FROM schema_version")[0]["version"])

    # --- resources -------------------------------------------------------------------------

    def insert(self, resource: ResourceRow, job: JobRow | None = None) -> None:
        """Insert a resource (and the job that will produce it) in one transaction."""
        with self._transaction() as conn:
            conn.execute(
                "INSERT INTO resources (id, kind, created_at, status, parent_id, job_id, "
                "request, summary, error) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    resource.id,
                    resource.kind,
                    resource.created_at,
                    resource.status,
                    resource.parent_id,
                    resource.job_id,
                    _dumps(resource.request),
                    _dumps(resource.summary),
                    _dumps(resource.error),
                ),
            )
            if job is not None:
                conn.execute(
                    "INSERT INTO jobs (id, kind, target_id, created_at, status) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (job.id, job.kind, job.target_id, job.created_at, job.status),
                )

    def get(self, kind: Kind, resource_id: str) -> ResourceRow | None:
        """The resource of this kind and id, or None."""
        rows = self._read("SELECT * FROM resources WHERE id = ? AND kind = ?", (resource_id, kind))
        return _resource(rows[0]) if rows else None

    def list_resources(
        self, kind: Kind, *, offset: int, limit: int, status: str | None = None
    ) -> tuple[list[ResourceRow], int]:
        """A page of resources of ``kind`` (oldest first; only ``status`` if given), the count."""
        where = "WHERE kind = ? AND status = COALESCE(?, status)"
        rows = self._read(
            f"SELECT * FROM resources {where} ORDER BY created_at, id LIMIT ? OFFSET ?",
            (kind, status, limit, offset),
        )
        count = self._read(f"SELECT COUNT(*) AS n FROM resources {where}", (kind, status))[0]["n"]
        return [_resource(r) for r in rows], int(count)

    def dependents(self, resource_id: str) -> list[ResourceRow]:
        """Every resource made from this one, directly or not (children before grandchildren)."""
        rows = self._read(
            "WITH RECURSIVE dep(id, depth) AS ("
            " SELECT id, 1 FROM resources WHERE parent_id = ?"
            " UNION ALL SELECT r.id, dep.depth + 1 FROM resources r"
            " JOIN dep ON r.parent_id = dep.id)"
            " SELECT resources.* FROM resources JOIN dep USING (id)"
            " ORDER BY dep.depth, resources.created_at, resources.id",
            (resource_id,),
        )
        return [_resource(r) for r in rows]

    def delete(self, resource_ids: list[str]) -> None:
        """Delete these resources (given children first, or all at once) in one transaction."""
        with self._transaction() as conn:
            conn.execute("PRAGMA defer_foreign_keys = ON")
            conn.executemany("DELETE FROM resources WHERE id = ?", [(i,) for i in resource_ids])

    def all_ids(self) -> set[str]:
        """The ids of every resource (start-up uses them to find orphaned artifacts)."""
        return {r["id"] for r in self._read("SELECT id FROM resources")}

    # --- jobs ------------------------------------------------------------------------------

    def get_job(self, job_id: str) -> JobRow | None:
        """The job with this id, or None."""
        rows = self._read("SELECT * FROM jobs WHERE id = ?", (job_id,))
        return _job(rows[0]) if rows else None

    def list_jobs(
        self, *, offset: int, limit: int, status: str | None = None
    ) -> tuple[list[JobRow], int]:
        """A page of jobs (oldest first; only ``status`` if given) and their total count."""
        where = "WHERE status = COALESCE(?, status)"
        rows = self._read(
            f"SELECT * FROM jobs {where} ORDER BY created_at, id LIMIT ? OFFSET ?",
            (status, limit, offset),
        )
        count = self._read(f"SELECT COUNT(*) AS n FROM jobs {where}", (status,))[0]["n"]
        return [_job(r) for r in rows], int(count)

    def job_counts(self) -> dict[str, int]:
        """Number of jobs per status (every status present, zero if none)."""
        counts = dict.fromkeys(("queued", "running", "succeeded", "failed", "cancelled"), 0)
        for row in self._read("SELECT status, COUNT(*) AS n FROM jobs GROUP BY status"):
            counts[row["status"]] = int(row["n"])
        return counts

    def start_job(self, job_id: str) -> bool:
        """Move a queued job to running; False if it is not queued (cancelled meanwhile)."""
        with self._transaction() as conn:
            cur = conn.execute(
                "UPDATE jobs SET status = 'running', started_at = ? "
                "WHERE id = ? AND status = 'queued' AND cancel_requested = 0",
                (utc_now(), job_id),
            )
        return cur.rowcount == 1

    def report_progress(
        self, job_id: str, progress: float, iteration: int | None, residual: float | None
    ) -> bool:
        """Record a running job's progress; return whether cancellation was requested."""
        with self._transaction() as conn:
            conn.execute(
                "UPDATE jobs SET progress = ?, iteration = ?, residual = ? "
                "WHERE id = ? AND status = 'running'",
                (progress, iteration, residual, job_id),
            )
            row = conn.execute(
                "SELECT cancel_requested FROM jobs WHERE id = ?", (job_id,)
            ).fetchone()
        return row is None or bool(row["cancel_requested"])

    def complete_job(
        self,
        job_id: str,
        status: JobStatus,
        *,
        summary: dict[str, Any] | None = None,
        error: dict[str, Any] | None = None,
    ) -> bool:
        """End a job and record its resource's outcome, in one transaction.

        ``succeeded`` makes the target resource ``ready`` with ``summary`` (its artifacts must
        already be in place); ``failed`` and ``cancelled`` make it ``failed`` with ``error``.
        Returns False (and changes nothing) if the job had already ended.
        """
        progress = ", progress = 1" if status == "succeeded" else ""
        with self._transaction() as conn:
            cur = conn.execute(
                f"UPDATE jobs SET status = ?, error = ?, finished_at = ?{progress} "
                "WHERE id = ? AND status IN ('queued', 'running')",
                (status, _dumps(error), utc_now(), job_id),
            )
            if cur.rowcount != 1:
                return False
            conn.execute(
                "UPDATE resources SET status = ?, summary = ?, error = ? "
                "WHERE job_id = ? AND status = 'processing'",
                (
                    "ready" if status == "succeeded" else "failed",
                    _dumps(summary),
                    _dumps(error),
                    job_id,
                ),
            )
        return True

    def request_cancel(self, job_id: str) -> JobRow | None:
        """Flag a job for cancellation (its worker stops at the next progress report)."""
        with self._transaction() as conn:
            conn.execute(
                "UPDATE jobs SET cancel_requested = 1 "
                "WHERE id = ? AND status IN ('queued', 'running')",
                (job_id,),
            )
            row = conn.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _job(row)

    def recover(self, error: dict[str, Any]) -> list[str]:
        """Fail every queued or running job and its resource (start-up after a crash).

        Decision: interrupted jobs are failed, not re-queued. A re-run would silently repeat
        work the client may already have given up on, and failing says plainly what happened;
        the client resubmits. Returns the ids of the jobs that were failed.
        """
        now = utc_now()
        with self._transaction() as conn:
            rows = conn.execute(
                "SELECT id FROM jobs WHERE status IN ('queued', 'running')"
            ).fetchall()
            text = _dumps(error)
            for row in rows:
                conn.execute(
                    "UPDATE jobs SET status = 'failed', error = ?, finished_at = ? WHERE id = ?",
                    (text, now, row["id"]),
                )
                conn.execute(
                    "UPDATE resources SET status = 'failed', error = ? "
                    "WHERE job_id = ? AND status = 'processing'",
                    (text, row["id"]),
                )
        return [row["id"] for row in rows]
