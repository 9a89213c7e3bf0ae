"""Job leases on SQLite and PostgreSQL: taken at insert, renewed, expired jobs failed by others."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from service.store import JobRow, Store, utc_now
from tests.service.stores import database, insert_queued_solve

__all__ = ["database"]


def _node(database: Path | str, node_id: str, lease_seconds: float) -> Store:
    store = Store(database, node_id=node_id, lease_seconds=lease_seconds)
    store.initialize()
    return store


def _submit(store: Store) -> JobRow:
    job = insert_queued_solve(store)
    row = store.get_job(job.id)
    assert row is not None
    return row


def _error(owner: str | None, heartbeat: str | None) -> dict[str, Any]:
    return {"detail": f"node {owner} stopped heartbeating at {heartbeat}"}


def test_a_job_is_leased_to_the_node_that_inserted_it(database: Path | str) -> None:
    node = _node(database, "nd_a", lease_seconds=30.0)
    before = utc_now()
    job = _submit(node)
    assert job.owner_node == "nd_a"
    assert job.heartbeat_at is not None
    assert job.lease_expires_at is not None
    assert before <= job.heartbeat_at < job.lease_expires_at <= utc_now(30.0)


def test_renewal_extends_only_the_unfinished_jobs_of_the_node(database: Path | str) -> None:
    a, b = _node(database, "nd_a", 30.0), _node(database, "nd_b", 30.0)
    mine, done, theirs = _submit(a), _submit(a), _submit(b)
    a.complete_job(done.id, "succeeded", summary={})
    time.sleep(0.01)
    assert a.renew_leases() == 1
    renewed, ended, other = (a.get_job(j.id) for j in (mine, done, theirs))
    assert renewed is not None
    assert ended is not None
    assert other is not None
    assert renewed.lease_expires_at is not None
    assert mine.lease_expires_at is not None
    assert renewed.lease_expires_at > mine.lease_expires_at
    assert ended.lease_expires_at == done.lease_expires_at
    assert other.lease_expires_at == theirs.lease_expires_at
    assert Store(database).renew_leases() == 0  # a store without a node holds no lease


def test_a_node_fails_the_jobs_whose_lease_ran_out_and_only_those(database: Path | str) -> None:
    dead = _node(database, "nd_dead", lease_seconds=0.05)
    alive = _node(database, "nd_alive", lease_seconds=30.0)
    lost_running, lost_queued = _submit(dead), _submit(dead)
    dead.start_job(lost_running.id)
    kept, own_expired = _submit(alive), _submit(_node(database, "nd_alive", 0.0))
    time.sleep(0.1)
    failed = alive.expire_leases(_error)
    assert sorted(failed) == sorted([lost_running.id, lost_queued.id])
    for job in (lost_running, lost_queued):
        row = alive.get_job(job.id)
        assert row is not None
        assert row.status == "failed"
        assert row.error == {"detail": f"node nd_dead stopped heartbeating at {job.heartbeat_at}"}
        resource = alive.get("policy", job.target_id)
        assert resource is not None
        assert (resource.status, resource.error) == ("failed", row.error)
    for job in (kept, own_expired):
        row = alive.get_job(job.id)
        assert row is not None
        assert row.status == "queued"
    assert alive.expire_leases(_error) == []


def test_a_job_without_a_lease_counts_as_expired(database: Path | str) -> None:
    orphan = _submit(_node(database, "nd_x", 30.0))
    legacy = _submit(Store(database))  # as a version-1 job: no owner, no lease
    assert legacy.owner_node is None
    assert _node(database, "nd_y", 30.0).expire_leases(_error) == [legacy.id]
    row = Store(database).get_job(orphan.id)
    assert row is not None
    assert row.status == "queued"


def test_a_restarting_node_fails_only_its_own_earlier_jobs(database: Path | str) -> None:
    a, b = _node(database, "nd_a", 30.0), _node(database, "nd_b", 30.0)
    mine, theirs = _submit(a), _submit(b)
    assert a.recover({"detail": "restart"}, owner_node="nd_a") == [mine.id]
    row = b.get_job(theirs.id)
    assert row is not None
    assert row.status == "queued"


def test_expiry_does_not_take_a_job_whose_lease_was_renewed(database: Path | str) -> None:
    slow = _node(database, "nd_slow", lease_seconds=0.05)
    job = _submit(slow)
    time.sleep(0.1)
    slow.lease_seconds = 30.0
    slow.renew_leases()  # renewed after it had run out: the node was only slow
    assert _node(database, "nd_other", 30.0).expire_leases(_error) == []
    row = slow.get_job(job.id)
    assert row is not None
    assert row.status == "queued"
