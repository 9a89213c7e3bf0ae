"""Two real ``sigmaq serve`` nodes on one PostgreSQL database and one shared data directory.

Work accepted by one node is visible to, and usable through, the other: upload on one, fit and
solve through the other, ``act`` on both. Then one node is killed (SIGKILL to its whole
process group, job worker included) in the middle of a solve it runs: the other node fails that
job, naming the dead node and its last heartbeat, within the stated bound (lease + heartbeat),
and everything acknowledged before the kill reads back unchanged through the survivor.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.store import Store
from tests.service._server import Server, start_server
from tests.service.test_crash import (
    ESTIMATOR,
    EXAMPLES,
    SLOW_GRID,
    SLOW_LOG,
    fit,
    post_solve,
    snapshot,
    synthetic_csv,
    until,
    upload,
    wait_job,
)

LEASE_S = 3.0
HEARTBEAT_S = 0.5
# What the bound does not cover: polling, and a loaded machine's scheduling delays.
SLACK_S = 3.0
# A node's start imports numpy, scipy, pandas and pyarrow (and distributed with the dask
# executor): 27 s were seen on this machine under a load average of 11, against the 30 s
# that tests/service/_server.py allows by default.
NODE_START_TIMEOUT_S = 90.0


@contextmanager
def two_nodes(
    data_dir: Path, envs: dict[str, dict[str, str]], logs: Path
) -> Iterator[list[Server]]:
    """Start one node per ``envs`` item at once (their imports overlap); stop them all."""
    with ExitStack() as stack, ThreadPoolExecutor(len(envs)) as pool:
        futures = [
            pool.submit(
                start_server,
                data_dir,
                log_path=logs / f"{name}.log",
                env=env,
                start_timeout=NODE_START_TIMEOUT_S,
            )
            for name, env in envs.items()
        ]
        servers = []
        for future in futures:
            # Every started node is stopped, even when another failed to start.
            if future.exception() is None:
                servers.append(stack.enter_context(_stopping(future.result())))
        for future in futures:
            future.result()
        yield servers


@contextmanager
def _stopping(server: Server) -> Iterator[Server]:
    try:
        yield server
    finally:
        server.stop()


def node_env(database_url: str, node_id: str, tmp: Path) -> dict[str, str]:
    """The settings of one node on ``database_url`` with this test's short lease."""
    tmp.mkdir(exist_ok=True)
    return {
        "SIGMAQ_DATABASE_URL": database_url,
        "SIGMAQ_NODE_ID": node_id,
        "SIGMAQ_LEASE_SECONDS": str(LEASE_S),
        "SIGMAQ_HEARTBEAT_SECONDS": str(HEARTBEAT_S),
        "SIGMAQ_WORKERS": "1",
        "TMPDIR": str(tmp),
    }


def act(client: httpx.Client, policy_id: str, states: list[list[float]]) -> Any:
    """``act`` on ``states`` through ``client``; the answer's JSON."""
    response = client.post(f"/v1/policies/{policy_id}/act", json={"states": states})
    assert response.status_code == 200, response.text
    return response.json()


# ~2 server starts, a worker process's start and a 3 s solve; the bound is generous because
# the job worker's start (imports) takes many seconds on a loaded 2-core machine.
@pytest.mark.timeout(120)
def wait_iterating(client: httpx.Client, job_id: str) -> None:
    """Wait until the job runs and has reported a solver iteration."""

    def iterating() -> dict[str, Any] | None:
        job: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        assert job["status"] in ("queued", "running"), job
        return job if job["status"] == "running" and (job["iteration"] or 0) >= 1 else None

    until(iterating, "node a's solve to report an iteration")


def wait_ended(client: httpx.Client, job_id: str) -> dict[str, Any]:
    """The job once it is neither queued nor running (bounded by the lease and some slack)."""

    def ended() -> dict[str, Any] | None:
        job: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        return None if job["status"] in ("queued", "running") else job

    return until(ended, "node b to fail the dead node's job", timeout=LEASE_S + 20.0)


def assert_failed_by_lease(job: dict[str, Any], waited: float, heartbeat_at: str) -> str:
    """Node b failed node a's job within the bound, naming a beat no older than ``heartbeat_at``.

    Returns:
        The job's error detail.
    """
    assert job["status"] == "failed", job
    assert waited <= LEASE_S + HEARTBEAT_S + SLACK_S, waited
    detail: str = job["error"]["detail"]
    assert detail.startswith("node nd_a stopped heartbeating at "), detail
    last_beat = detail.removeprefix("node nd_a stopped heartbeating at ").split(";")[0]
    assert last_beat >= heartbeat_at
    return detail


def test_two_nodes_share_the_work_and_a_killed_nodes_solve_is_failed_by_the_other(
    tmp_path: Path, postgres_url: str
) -> None:
    data_dir = tmp_path / "data"
    envs = {
        "a": node_env(postgres_url, "nd_a", tmp_path / "tmp_a"),
        "b": node_env(postgres_url, "nd_b", tmp_path / "tmp_b"),
    }
    with (
        two_nodes(data_dir, envs, tmp_path) as (a, b),
        a.client() as on_a,
        b.client() as on_b,
    ):
        spec = json.loads((EXAMPLES / "table1.json").read_text())
        dataset = upload(on_a, (EXAMPLES / "table1.csv").read_bytes(), spec["log"])
        model_id = fit(on_b, dataset["id"], spec["grid"], spec["estimator"])
        accepted = post_solve(on_b, model_id, **spec["solve"])
        assert wait_job(on_a, accepted["job_id"])["status"] == "succeeded"
        states = [[1.0], [2.0], [2.0]]
        acted = act(on_a, accepted["id"], states)
        assert acted == act(on_b, accepted["id"], states)
        assert acted["count"] == 3
        before = snapshot(on_a, dataset["id"], model_id, accepted["id"])
        assert snapshot(on_b, dataset["id"], model_id, accepted["id"]) == before

        slow_dataset = upload(on_b, synthetic_csv(), SLOW_LOG)
        slow_model = fit(on_b, slow_dataset["id"], SLOW_GRID, ESTIMATOR)
        slow = post_solve(
            on_a, slow_model, xi=1.0, gamma=0.99, method="full", objective="certain-optimal"
        )

        wait_iterating(on_b, slow["job_id"])
        # The lease is not part of the API: read it from the database.
        leased = Store(postgres_url).get_job(slow["job_id"])
        assert leased is not None
        assert leased.owner_node == "nd_a"
        assert leased.heartbeat_at is not None
        a.kill()
        killed = time.monotonic()

        job = wait_ended(on_b, slow["job_id"])
        detail = assert_failed_by_lease(job, time.monotonic() - killed, leased.heartbeat_at)
        policy = on_b.get(f"/v1/policies/{slow['id']}")
        assert policy.status_code == 409
        assert detail in policy.json()["detail"]

        assert snapshot(on_b, dataset["id"], model_id, accepted["id"]) == before
        assert act(on_b, accepted["id"], states) == acted
        listed = on_b.get("/v1/datasets").json()["data"]
        assert [d["id"] for d in listed] == [dataset["id"], slow_dataset["id"]]
        quick = post_solve(on_b, slow_model, xi=0.0, gamma=0.9, method="diagonal")
        assert wait_job(on_b, quick["job_id"])["status"] == "succeeded"
