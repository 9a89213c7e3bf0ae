"""Two real ``sigmaq serve`` nodes on one PostgreSQL database and one Dask cluster.

The cluster is real processes (``dask scheduler`` and two ``dask worker --nthreads 1``); both
nodes run ``SIGMAQ_EXECUTOR=dask`` against it with every upload and fit as a job, so the
ingest, the fit and the solve all run on the workers. Upload on one node, fit and solve
through the other, ``act`` on both. Then node a is killed (SIGKILL to its process group) in
the middle of a solve it submitted: its Dask task goes on without it, but nobody renews its
lease, so node b fails the job, naming node a and its last heartbeat, within lease +
heartbeat; the orphaned task then stops at its next progress report and its late outcome
changes nothing; everything acknowledged reads back unchanged, and the cluster takes new work.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from distributed import Client, get_task_stream

from service.store import Store
from tests.service._dask_cluster import START_TIMEOUT_S, dask_cluster
from tests.service.test_crash import (
    ESTIMATOR,
    EXAMPLES,
    SLOW_GRID,
    SLOW_LOG,
    post_solve,
    snapshot,
    synthetic_csv,
    until,
    wait_job,
)
from tests.service.test_two_nodes import (
    act,
    assert_failed_by_lease,
    node_env,
    two_nodes,
    wait_ended,
    wait_iterating,
)


def _created(client: httpx.Client, response: httpx.Response, path: str) -> dict[str, Any]:
    """The resource a POST created, once its job (if any) succeeded."""
    assert response.status_code in (201, 202), response.text
    body: dict[str, Any] = response.json()
    if body.get("job_id") is not None:
        job = wait_job(client, body["job_id"])
        assert job["status"] == "succeeded", job
    final = client.get(f"{path}/{body['id']}")
    assert final.status_code == 200, final.text
    return {**final.json(), "job_id": body.get("job_id")}


def _upload(client: httpx.Client, data: bytes, log_spec: dict[str, Any]) -> dict[str, Any]:
    files = {"file": ("log.csv", data, "text/csv")}
    response = client.post("/v1/datasets", files=files, data={"spec": json.dumps(log_spec)})
    return _created(client, response, "/v1/datasets")


def _fit(client: httpx.Client, dataset_id: str, grid: Any, estimator: Any) -> dict[str, Any]:
    body = {"dataset_id": dataset_id, "grid": grid, "estimator": estimator}
    return _created(client, client.post("/v1/models", json=body), "/v1/models")


def _executing(dask: Client, worker: str) -> int:
    """How many tasks ``worker`` is running, those the scheduler has released included."""

    def count(dask_worker: Any) -> int:
        return len(dask_worker.state.executing)

    counts: dict[str, int] = dask.run(count, workers=[worker])
    return counts[worker]


# The scheduler, two workers and two nodes start, four small jobs and the slow one run, then
# the kill: 98 s and 117 s under load averages of 10 and 12 on this 2-core machine (most of it
# the processes' imports), so the bound is 180 s rather than 120 s.
@pytest.mark.timeout(180)
def test_two_nodes_on_one_dask_cluster_share_the_work_and_a_killed_nodes_job_ends(
    tmp_path: Path, postgres_url: str
) -> None:
    data_dir = tmp_path / "data"
    with dask_cluster(tmp_path / "dask") as cluster, Client(cluster.address) as dask:
        on_cluster = {
            "SIGMAQ_EXECUTOR": "dask",
            "SIGMAQ_DASK_SCHEDULER": cluster.address,
            # Every upload and fit is a job too, so that all three kinds run on the workers.
            "SIGMAQ_INLINE_BYTES": "0",
            "SIGMAQ_INLINE_ROWS": "0",
        }
        envs = {
            "a": node_env(postgres_url, "nd_a", tmp_path / "tmp_a") | on_cluster,
            "b": node_env(postgres_url, "nd_b", tmp_path / "tmp_b") | on_cluster,
        }
        with (
            two_nodes(data_dir, envs, tmp_path) as (a, b),
            a.client() as on_a,
            b.client() as on_b,
        ):
            dask.wait_for_workers(2, timeout=START_TIMEOUT_S)
            spec = json.loads((EXAMPLES / "table1.json").read_text())
            with get_task_stream(dask) as stream:
                dataset = _upload(on_a, (EXAMPLES / "table1.csv").read_bytes(), spec["log"])
                model = _fit(on_b, dataset["id"], spec["grid"], spec["estimator"])
                accepted = post_solve(on_b, model["id"], **spec["solve"])
                assert wait_job(on_a, accepted["job_id"])["status"] == "succeeded"
            ran = {str(task["key"]) for task in stream.data}
            for job_id in (dataset["job_id"], model["job_id"], accepted["job_id"]):
                assert f"sigmaq-job-{job_id}" in ran, sorted(ran)
            states = [[1.0], [2.0], [2.0]]
            acted = act(on_a, accepted["id"], states)
            assert acted == act(on_b, accepted["id"], states)
            assert acted["count"] == 3
            before = snapshot(on_a, dataset["id"], model["id"], accepted["id"])
            assert snapshot(on_b, dataset["id"], model["id"], accepted["id"]) == before

            slow_dataset = _upload(on_b, synthetic_csv(), SLOW_LOG)
            slow_model = _fit(on_b, slow_dataset["id"], SLOW_GRID, ESTIMATOR)["id"]
            slow = post_solve(
                on_a, slow_model, xi=1.0, gamma=0.99, method="full", objective="certain-optimal"
            )

            wait_iterating(on_b, slow["job_id"])
            leased = Store(postgres_url).get_job(slow["job_id"])
            assert leased is not None
            assert (leased.owner_node, leased.heartbeat_at is not None) == ("nd_a", True)
            key = f"sigmaq-job-{slow['job_id']}"
            holder = next(w for w, keys in dask.processing().items() if key in keys)
            pid = dask.run(os.getpid, workers=[holder])[holder]
            # The solve would go on without node a and might finish inside the lease on a fast
            # machine (the job would then succeed, which is no test of the bound): its worker
            # is stopped from just before the kill until node b has failed the job.
            os.kill(pid, signal.SIGSTOP)
            try:
                a.kill()
                killed = time.monotonic()

                job = wait_ended(on_b, slow["job_id"])
                waited = time.monotonic() - killed
            finally:
                os.kill(pid, signal.SIGCONT)
            detail = assert_failed_by_lease(job, waited, leased.heartbeat_at)

            # The orphaned task finds its job no longer running and stops; what it records
            # then changes nothing.
            until(lambda: _executing(dask, holder) == 0, "the orphaned task to stop")
            assert on_b.get(f"/v1/jobs/{slow['job_id']}").json() == job
            policy = on_b.get(f"/v1/policies/{slow['id']}")
            assert policy.status_code == 409
            assert detail in policy.json()["detail"]

            assert snapshot(on_b, dataset["id"], model["id"], accepted["id"]) == before
            assert act(on_b, accepted["id"], states) == acted
            listed = on_b.get("/v1/datasets").json()["data"]
            assert [d["id"] for d in listed] == [dataset["id"], slow_dataset["id"]]
            quick = post_solve(on_b, slow_model, xi=0.0, gamma=0.9, method="diagonal")
            assert wait_job(on_b, quick["job_id"])["status"] == "succeeded"
