"""The metadata store: SQLAlchemy Core over SQLite (the default) or PostgreSQL, one interface.

Three tables. ``resources`` holds datasets, models and policies (``kind``), each with the id of
the resource it was made from (``parent_id``: a model's dataset, a policy's model) and of the
job that produces its artifacts. ``jobs`` holds the job rows that workers update with their
progress, and the lease of the API node that runs each job (:mod:`service.store.leases`).
``dataset_parts`` holds the parts appended to datasets (:mod:`service.store.parts`).

A :class:`Store` is named by the SQLite file's path or by a database URL, so it can be
re-created in worker processes from that value alone; the processes share nothing else.
Every write is one short transaction, committed before the call returns (acknowledged =
durable: SQLite with ``synchronous=FULL``, PostgreSQL's commit). State transitions are
conditional UPDATEs (``start_job`` only from ``queued``, ``complete_job`` only from
``queued`` or ``running``), atomic on both backends whatever the isolation level: the row
lock the UPDATE takes makes a second, concurrent transition match no row.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from sqlalchemy import (
    ColumnElement,
    Connection,
    Select,
    Table,
    TextClause,
    bindparam,
    func,
    select,
    text,
    update,
)
from sqlalchemy.exc import IntegrityError

from service.resources import JobStatus, Kind
from service.store import leases, migrate, parts
from service.store.engine import (
    database_url,
    enable_wal,
    engine_for,
    sqlite_path,
    sqlite_reader,
)
from service.store.parts import PartRow
from service.store.rows import ACTIVE, JobRow, ResourceRow, dumps, job_from, resource_from
from service.store.rows import utc_now as _now
from service.store.schema import dataset_parts, jobs, resources, schema_version

__all__ = ["Store"]

_DEPENDENTS = text(
    "WITH RECURSIVE dep(id, depth) AS ("
    " SELECT id, 1 FROM resources WHERE parent_id = :root"
    " UNION ALL SELECT r.id, dep.depth + 1 FROM resources r"
    " JOIN dep ON r.parent_id = dep.id)"
    " SELECT resources.* FROM resources JOIN dep ON resources.id = dep.id"
    " ORDER BY dep.depth, resources.created_at, resources.id"
)


# Built once: the hot reads (act and healthz read a row each) then skip building the
# expression, and SQLAlchemy's compiled cache finds them at once.
_GET = select(resources).where(
    resources.c.id == bindparam("id"), resources.c.kind == bindparam("kind")
)
_PARTS = (
    select(dataset_parts)
    .where(dataset_parts.c.dataset_id == bindparam("dataset_id"))
    .order_by(dataset_parts.c.number)
)
_GET_JOB = select(jobs).where(jobs.c.id == bindparam("id"))
_VERSION = select(schema_version.c.version)
# Two appends to one dataset at once race for a number; the loser retries with the next.
_PART_ATTEMPTS = 5
_COUNTS = select(jobs.c.status, func.count().label("n")).group_by(jobs.c.status)


class Store:
    """Metadata store (call :meth:`initialize` once per process start before serving).

    Args:
        target: The SQLite file's path, or a database URL (``sqlite:///…``,
            ``postgresql://…``).
        node_id: The API node this store belongs to; jobs it inserts are leased to that node
            (None in worker processes and tools, which never insert jobs).
        lease_seconds: How long a lease lasts unless the node renews it.
    """

    def __init__(
        self, target: Path | str, *, node_id: str | None = None, lease_seconds: float = 10.0
    ) -> None:
        self.url = database_url(target)
        self.path = sqlite_path(self.url)
        """The SQLite file (None on PostgreSQL)."""
        self.node_id = node_id
        self.lease_seconds = lease_seconds

    @property
    def is_sqlite(self) -> bool:
        """Whether the database is a SQLite file (one node only: see service.dirlock)."""
        return self.path is not None

    @property
    def name(self) -> str:
        """The database as messages name it: the SQLite path, or the URL without password."""
        if self.path is not None:
            return str(self.path)
        return self.url.render_as_string(hide_password=True)

    def _read(
        self, statement: Select[Any] | TextClause, params: dict[str, Any] | None = None
    ) -> Sequence[Mapping[Any, Any]]:
        """Every row of one query, read to its end (no snapshot or transaction stays open)."""
        reader = sqlite_reader(self.url)
        if reader is not None:
            return reader.read(statement, params or {})
        with engine_for(self.url).connect() as conn:
            return conn.execute(statement, params).mappings().all()

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[Connection]:
        """One write transaction, committed when the block ends (rolled back if it raises)."""
        with engine_for(self.url).begin() as conn:
            if self.is_sqlite:
                # IMMEDIATE takes the write lock up front, so that read-then-write sequences
                # (status transitions) cannot interleave with another writer.
                conn.exec_driver_sql("BEGIN IMMEDIATE")
            yield conn

    def initialize(self) -> None:
        """Create or upgrade the schema (Alembic), and on SQLite switch the file to WAL.

        Raises:
            service.store.migrate.SchemaMismatch: The database was written by a newer SigmaQ
                (a RuntimeError).
        """
        engine = engine_for(self.url)
        if self.is_sqlite:
            # WAL (persistent in the file) lets readers (the API) run while a worker writes.
            enable_wal(engine)
        migrate.upgrade(engine, self.name)

    def schema_version(self) -> int:
        """The schema version recorded in the database."""
        return int(self._read(_VERSION)[0]["version"])

    # --- resources -------------------------------------------------------------------------

    def insert(self, resource: ResourceRow, job: JobRow | None = None) -> None:
        """Insert a resource (and the job that will produce it) in one transaction.

        The job is leased to this store's node, if it has one, from the moment it exists: a
        node that dies before it runs the job leaves a lease that runs out.
        """
        with self._transaction() as conn:
            conn.execute(
                resources.insert().values(
                    id=resource.id,
                    kind=resource.kind,
                    created_at=resource.created_at,
                    status=resource.status,
                    parent_id=resource.parent_id,
                    job_id=resource.job_id,
                    request=dumps(resource.request),
                    summary=dumps(resource.summary),
                    error=dumps(resource.error),
                )
            )
            if job is not None:
                self._insert_job(conn, job)

    def _insert_job(self, conn: Connection, job: JobRow) -> None:
        lease: dict[str, Any] = {}
        if self.node_id is not None:
            lease = leases.fresh_lease(self.node_id, self.lease_seconds)
        conn.execute(
            jobs.insert().values(
                id=job.id,
                kind=job.kind,
                target_id=job.target_id,
                created_at=job.created_at,
                status=job.status,
                progress=0.0,
                cancel_requested=0,
                **lease,
            )
        )

    def insert_part(self, job: JobRow, size_bytes: int) -> PartRow:
        """Insert the next part of dataset ``job.target_id`` and its queued job, atomically.

        The part gets the next free number; two appends racing for one number are serialised
        by the (dataset, number) key: the loser takes the next number.

        Raises:
            sqlalchemy.exc.IntegrityError: The dataset no longer exists.
        """
        for attempt in range(_PART_ATTEMPTS):
            try:
                with self._transaction() as conn:
                    number = parts.next_number(conn, job.target_id)
                    row = PartRow(
                        dataset_id=job.target_id,
                        number=number,
                        job_id=job.id,
                        created_at=job.created_at,
                        status="processing",
                        size_bytes=size_bytes,
                    )
                    conn.execute(
                        dataset_parts.insert().values(
                            dataset_id=row.dataset_id,
                            number=row.number,
                            job_id=row.job_id,
                            created_at=row.created_at,
                            status=row.status,
                            size_bytes=row.size_bytes,
                        )
                    )
                    self._insert_job(conn, job)
                return row
            except IntegrityError:
                if attempt + 1 == _PART_ATTEMPTS or self.get("dataset", job.target_id) is None:
                    raise
        raise AssertionError  # unreachable: the loop returns or raises

    def list_parts(self, dataset_id: str) -> list[PartRow]:
        """The parts appended to a dataset, by number."""
        rows = self._read(_PARTS, {"dataset_id": dataset_id})
        return [parts.part_from(r) for r in rows]

    def get(self, kind: Kind, resource_id: str) -> ResourceRow | None:
        """The resource of this kind and id, or None."""
        rows = self._read(_GET, {"id": resource_id, "kind": kind})
        return resource_from(rows[0]) if rows else None

    def list_resources(
        self, kind: Kind, *, offset: int, limit: int, status: str | None = None
    ) -> tuple[list[ResourceRow], int]:
        """A page of resources of ``kind`` (oldest first), and how many match in all.

        Args:
            kind: ``dataset``, ``model`` or ``policy``.
            offset: Rows to skip (the API bounds it far below 2⁶³).
            limit: Largest number of rows to return.
            status: Only resources with this status (``processing``, ``ready``,
                ``failed``); None for all.
        """
        where: list[ColumnElement[bool]] = [resources.c.kind == kind]
        if status is not None:
            where.append(resources.c.status == status)
        rows, count = self._page(resources, where, offset, limit)
        return [resource_from(r) for r in rows], count

    def _page(
        self, table: Table, where: list[ColumnElement[bool]], offset: int, limit: int
    ) -> tuple[Sequence[Mapping[Any, Any]], int]:
        """The rows of ``table`` matching ``where`` on one page (oldest first), and their count."""
        rows = self._read(
            select(table)
            .where(*where)
            .order_by(table.c.created_at, table.c.id)
            .limit(limit)
            .offset(offset)
        )
        count = self._read(select(func.count().label("n")).select_from(table).where(*where))
        return rows, int(count[0]["n"])

    def dependents(self, resource_id: str) -> list[ResourceRow]:
        """Every resource made from this one, directly or not (children before grandchildren)."""
        return [resource_from(r) for r in self._read(_DEPENDENTS, {"root": resource_id})]

    def delete(self, resource_ids: list[str]) -> None:
        """Delete these resources (given children first, or all at once) in one transaction."""
        if not resource_ids:
            return
        with self._transaction() as conn:
            # A resource and its dependents go together, in any order: the parent check
            # waits for the commit.
            if self.is_sqlite:
                conn.exec_driver_sql("PRAGMA defer_foreign_keys = ON")
            else:
                conn.exec_driver_sql("SET CONSTRAINTS ALL DEFERRED")
            conn.execute(dataset_parts.delete().where(dataset_parts.c.dataset_id.in_(resource_ids)))
            conn.execute(resources.delete().where(resources.c.id.in_(resource_ids)))

    def all_ids(self) -> set[str]:
        """The ids of every resource and of every part's job (start-up finds orphans by them)."""
        ids = {r["id"] for r in self._read(select(resources.c.id))}
        return ids | {r["job_id"] for r in self._read(select(dataset_parts.c.job_id))}

    # --- jobs ------------------------------------------------------------------------------

    def get_job(self, job_id: str) -> JobRow | None:
        """The job with this id, or None."""
        rows = self._read(_GET_JOB, {"id": job_id})
        return job_from(rows[0]) if rows else None

    def list_jobs(
        self, *, offset: int, limit: int, status: str | None = None
    ) -> tuple[list[JobRow], int]:
        """A page of jobs (oldest first), and how many match in all.

        Args:
            offset: Rows to skip (the API bounds it far below 2⁶³).
            limit: Largest number of rows to return.
            status: Only jobs with this status (``queued``, ``running``, ``succeeded``,
                ``failed``, ``cancelled``); None for all.
        """
        where: list[ColumnElement[bool]] = [] if status is None else [jobs.c.status == status]
        rows, count = self._page(jobs, where, offset, limit)
        return [job_from(r) for r in rows], count

    def job_counts(self) -> dict[str, int]:
        """Number of jobs per status (every status present, zero if none)."""
        counts = dict.fromkeys(("queued", "running", "succeeded", "failed", "cancelled"), 0)
        for row in self._read(_COUNTS):
            counts[row["status"]] = int(row["n"])
        return counts

    def start_job(self, job_id: str) -> bool:
        """Move a queued job to running; False if it is not queued (cancelled meanwhile)."""
        with self._transaction() as conn:
            cur = conn.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.status == "queued", jobs.c.cancel_requested == 0)
                .values(status="running", started_at=_now())
            )
        return cur.rowcount == 1

    def report_progress(
        self,
        job_id: str,
        progress: float,
        iteration: int | None,
        residual: float | None,
        *,
        stage: str | None = None,
    ) -> bool:
        """Record a running job's progress; return whether the job should stop.

        ``stage`` is the name of the stage that began (:mod:`core.stages`); ``None`` keeps the
        stage already recorded.

        It should stop when cancellation was requested, and when the job is no longer
        running: it ended meanwhile, for instance failed by another node that found this
        job's lease expired (:mod:`service.store.leases`).
        """
        values: dict[str, Any] = {
            "progress": progress,
            "iteration": iteration,
            "residual": residual,
        }
        if stage is not None:
            values["stage"] = stage
        with self._transaction() as conn:
            conn.execute(
                update(jobs).where(jobs.c.id == job_id, jobs.c.status == "running").values(values)
            )
            row = conn.execute(
                select(jobs.c.cancel_requested, jobs.c.status).where(jobs.c.id == job_id)
            ).first()
        return row is None or bool(row.cancel_requested) or row.status != "running"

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
        values: dict[str, Any] = {"status": status, "error": dumps(error), "finished_at": _now()}
        if status == "succeeded":
            values["progress"] = 1.0
        with self._transaction() as conn:
            cur = conn.execute(
                update(jobs).where(jobs.c.id == job_id, jobs.c.status.in_(ACTIVE)).values(values)
            )
            if cur.rowcount != 1:
                return False
            conn.execute(
                update(resources)
                .where(resources.c.job_id == job_id, resources.c.status == "processing")
                .values(
                    status="ready" if status == "succeeded" else "failed",
                    summary=dumps(summary),
                    error=dumps(error),
                )
            )
            parts.end_part(conn, job_id, status == "succeeded", summary, error)
        return True

    def request_cancel(self, job_id: str) -> JobRow | None:
        """Flag a job for cancellation (its worker stops at the next progress report)."""
        with self._transaction() as conn:
            conn.execute(
                update(jobs)
                .where(jobs.c.id == job_id, jobs.c.status.in_(ACTIVE))
                .values(cancel_requested=1)
            )
            row = conn.execute(select(jobs).where(jobs.c.id == job_id)).mappings().first()
        return None if row is None else job_from(row)

    def recover(self, error: dict[str, Any], *, owner_node: str | None = None) -> list[str]:
        """Fail queued or running jobs and their resources (start-up after a crash).

        Decision: interrupted jobs are failed, not re-queued. A re-run would silently repeat
        work the client may already have given up on, and failing says plainly what happened;
        the client resubmits. Returns the ids of the jobs that were failed.

        Args:
            error: The problem object recorded in each job and resource.
            owner_node: Only the jobs leased to this node (a node restarting under the same
                id); None fails every job not ended, which is right only where one node can
                use the database (SQLite, behind the data directory's lock).
        """
        with self._transaction() as conn:
            where: list[ColumnElement[bool]] = [jobs.c.status.in_(ACTIVE)]
            if owner_node is not None:
                where.append(jobs.c.owner_node == owner_node)
            ids = list(conn.execute(select(jobs.c.id).where(*where)).scalars())
            leases.fail_jobs(conn, {job_id: error for job_id in ids})
        return ids

    # --- leases ----------------------------------------------------------------------------

    def renew_leases(self) -> int:
        """Extend the lease of every job of this store's node that has not ended.

        Returns:
            How many jobs' leases were renewed (0 without a node id).
        """
        if self.node_id is None:
            return 0
        with self._transaction() as conn:
            return leases.renew(conn, self.node_id, self.lease_seconds)

    def expire_leases(self, error_for: leases.ErrorFor) -> list[str]:
        """Fail the unfinished jobs whose lease ran out (their node stopped heartbeating).

        Jobs of this store's own node are never failed here: the node is alive, since it is
        the one asking. A job without a lease (made before schema version 2) counts as
        expired.

        Args:
            error_for: The problem object for a job, from its owner node and last heartbeat.

        Returns:
            The ids of the jobs that were failed.
        """
        with self._transaction() as conn:
            return leases.expire(conn, self.node_id, error_for)
