"""Job leases: which API node runs a job, and until when it has promised to be alive.

A job is leased to the node that accepted it, from its insert on (``owner_node``,
``heartbeat_at``, ``lease_expires_at``). The node renews the leases of its unfinished jobs
every few seconds (:class:`service.leases.LeaseKeeper`); a job whose lease ran out belongs
to a node that stopped, and any other node fails it with a reason naming that node and its
last heartbeat. Times are the nodes' clocks, compared as ISO 8601 text: the nodes' clocks
must agree to well within a lease (NTP does).

These helpers run inside a transaction of :class:`service.store.Store`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from sqlalchemy import Connection, or_, select, update

from service.store.parts import end_part
from service.store.rows import ACTIVE, dumps, utc_now
from service.store.schema import jobs, resources

__all__ = ["ErrorFor", "expire", "fail_jobs", "fresh_lease", "renew"]

ErrorFor = Callable[[str | None, str | None], dict[str, Any]]
"""The problem object for a job whose lease expired, from (owner node, last heartbeat)."""


def fresh_lease(node_id: str, lease_seconds: float) -> dict[str, str]:
    """The lease columns of a job that ``node_id`` takes now."""
    return {
        "owner_node": node_id,
        "heartbeat_at": utc_now(),
        "lease_expires_at": utc_now(lease_seconds),
    }


def renew(conn: Connection, node_id: str, lease_seconds: float) -> int:
    """Extend the leases of ``node_id``'s unfinished jobs; return how many there were."""
    cur = conn.execute(
        update(jobs)
        .where(jobs.c.owner_node == node_id, jobs.c.status.in_(ACTIVE))
        .values(heartbeat_at=utc_now(), lease_expires_at=utc_now(lease_seconds))
    )
    return int(cur.rowcount)


def expire(conn: Connection, node_id: str | None, error_for: ErrorFor) -> list[str]:
    """Fail the unfinished jobs of other nodes whose lease ran out; return their ids."""
    now = utc_now()
    expired = or_(jobs.c.lease_expires_at.is_(None), jobs.c.lease_expires_at < now)
    mine = (
        [] if node_id is None else [or_(jobs.c.owner_node.is_(None), jobs.c.owner_node != node_id)]
    )
    rows = conn.execute(
        select(jobs.c.id, jobs.c.owner_node, jobs.c.heartbeat_at).where(
            jobs.c.status.in_(ACTIVE), expired, *mine
        )
    ).all()
    errors = {row.id: error_for(row.owner_node, row.heartbeat_at) for row in rows}
    # The same condition again in the UPDATE: a lease renewed since the SELECT (a node that
    # was only slow) keeps its job.
    return fail_jobs(conn, errors, expired)


def fail_jobs(conn: Connection, errors: Mapping[str, dict[str, Any]], *where: Any) -> list[str]:
    """Fail these unfinished jobs and their resources or parts, each with its error; the ids."""
    failed = []
    now = utc_now()
    for job_id, error in errors.items():
        text = dumps(error)
        cur = conn.execute(
            update(jobs)
            .where(jobs.c.id == job_id, jobs.c.status.in_(ACTIVE), *where)
            .values(status="failed", error=text, finished_at=now)
        )
        if cur.rowcount != 1:
            continue
        conn.execute(
            update(resources)
            .where(resources.c.job_id == job_id, resources.c.status == "processing")
            .values(status="failed", error=text)
        )
        end_part(conn, job_id, False, None, error)
        failed.append(job_id)
    return failed
