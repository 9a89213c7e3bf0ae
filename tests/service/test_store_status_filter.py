"""``Store.list_resources`` and ``Store.list_jobs`` with ``status=``: only that status, counted."""

from pathlib import Path

import pytest

from service.store import JobRow, ResourceRow, Store, new_id, utc_now


@pytest.fixture
def store(tmp_path: Path) -> Store:
    s = Store(tmp_path / "db.sqlite3")
    s.initialize()
    return s


def _pair(kind: str = "policy") -> tuple[ResourceRow, JobRow]:
    rid = new_id(kind)  # type: ignore[arg-type]
    job = JobRow(
        id=new_id("job"), kind="solve", target_id=rid, created_at=utc_now(), status="queued"
    )
    row = ResourceRow(
        id=rid,
        kind=kind,  # type: ignore[arg-type]
        created_at=utc_now(),
        status="processing",
        parent_id=None,
        job_id=job.id,
        request={},
    )
    return row, job


def test_the_status_filter_keeps_one_status_and_counts_only_it(store: Store) -> None:
    pairs = [_pair() for _ in range(5)]
    for row, job in pairs:
        store.insert(row, job)
    # Jobs 0 and 3 succeed (their policies become ready), job 1 fails, 2 and 4 stay queued.
    for k, outcome in ((0, "succeeded"), (1, "failed"), (3, "succeeded")):
        assert store.start_job(pairs[k][1].id)
        assert store.complete_job(pairs[k][1].id, outcome)  # type: ignore[arg-type]
    ready, count = store.list_resources("policy", offset=0, limit=10, status="ready")
    assert ([r.id for r in ready], count) == ([pairs[0][0].id, pairs[3][0].id], 2)
    page, count = store.list_resources("policy", offset=1, limit=1, status="processing")
    assert ([r.id for r in page], count) == ([pairs[4][0].id], 2)
    assert store.list_resources("dataset", offset=0, limit=10, status="ready") == ([], 0)
    assert store.list_resources("policy", offset=0, limit=10)[1] == 5
    queued, count = store.list_jobs(offset=0, limit=10, status="queued")
    assert ([j.id for j in queued], count) == ([pairs[2][1].id, pairs[4][1].id], 2)
    failed, count = store.list_jobs(offset=0, limit=10, status="failed")
    assert ([j.id for j in failed], count) == ([pairs[1][1].id], 1)
    assert store.list_jobs(offset=0, limit=10, status="cancelled") == ([], 0)
    assert store.list_jobs(offset=0, limit=10)[1] == 5
