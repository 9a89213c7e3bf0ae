"""Jobs: status and progress, cancellation (queued and running), the real process pool."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.job_context import WorkerContext, cancelled
from service.main import create_app
from service.store import JobRow, Store
from service.worker import run_job
from tests.service.conftest import (
    ESTIMATOR,
    GRID,
    chain_log,
    make_settings,
    problem,
    upload,
    wait_job,
)


class HeldExecutor:
    """The JobExecutor interface, running jobs only when the test releases them."""

    def __init__(self, context: WorkerContext) -> None:
        self.context = context
        self.store = Store(context.db_path)
        self.held: list[str] = []

    def submit(self, job_id: str) -> None:
        self.held.append(job_id)

    def cancel(self, job_id: str) -> JobRow | None:
        return self.store.request_cancel(job_id)

    def status(self, job_id: str) -> JobRow | None:
        return self.store.get_job(job_id)

    def shutdown(self) -> None:
        self.held.clear()

    def release(self) -> None:
        while self.held:
            run_job(self.context, self.held.pop(0))


@pytest.fixture
def held(tmp_path: Path) -> Iterator[tuple[TestClient, HeldExecutor]]:
    app = create_app(make_settings(tmp_path))
    app.state.executor.shutdown()
    executor = HeldExecutor(app.state.context)
    app.state.executor = executor
    with TestClient(app) as client:
        yield client, executor


def _model(client: TestClient) -> str:
    ds = upload(client, chain_log(episodes=4, steps=20)).json()
    md = client.post(
        "/v1/models", json={"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
    ).json()
    model_id: str = md["id"]
    return model_id


def _policy(client: TestClient, model_id: str, **solve: Any) -> dict[str, Any]:
    response = client.post(
        "/v1/policies",
        # The certain-optimal solve iterates (progress, iteration, residual are tested here).
        json={"model_id": model_id, "gamma": 0.9, "xi": 1.0, "objective": "certain-optimal"}
        | solve,
    )
    assert response.status_code == 202, response.text
    body: dict[str, Any] = response.json()
    return body


def test_a_queued_policy_answers_409_with_its_job(held: tuple[TestClient, HeldExecutor]) -> None:
    client, _ = held
    accepted = _policy(client, _model(client))
    job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
    assert (job["status"], job["kind"], job["target_id"]) == ("queued", "solve", accepted["id"])
    response = client.get(f"/v1/policies/{accepted['id']}")
    body = problem(response, 409)
    assert response.headers["retry-after"] == "1"
    assert body["job_id"] == accepted["job_id"]
    assert body["detail"] == (
        f"policy {accepted['id']!r} is not solved yet (job {accepted['job_id']} queued, 0 % "
        f"done); poll GET /v1/jobs/{accepted['job_id']} and retry when it has succeeded"
    )
    problem(client.get(f"/v1/policies/{accepted['id']}/table"), 409)


def test_a_job_that_has_not_ended_says_when_to_poll_again(
    held: tuple[TestClient, HeldExecutor],
) -> None:
    client, executor = held
    accepted = _policy(client, _model(client))
    queued = client.get(f"/v1/jobs/{accepted['job_id']}")
    assert (queued.json()["status"], queued.headers.get("retry-after")) == ("queued", "1")
    executor.release()
    ended = client.get(f"/v1/jobs/{accepted['job_id']}")
    assert (ended.json()["status"], ended.headers.get("retry-after")) == ("succeeded", None)


def test_cancelling_a_queued_job_stops_it_before_it_runs(
    held: tuple[TestClient, HeldExecutor],
) -> None:
    client, executor = held
    accepted = _policy(client, _model(client))
    response = client.delete(f"/v1/jobs/{accepted['job_id']}")
    assert response.status_code == 202
    assert response.json()["cancel_requested"] is True
    executor.release()
    job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
    assert job["status"] == "cancelled"
    assert job["error"] == cancelled(accepted["job_id"])
    body = problem(client.get(f"/v1/policies/{accepted['id']}"), 409)
    assert body["detail"] == (
        f"policy {accepted['id']!r} has no report: its solve failed (the job was cancelled "
        "before it finished; resubmit the request to run it again)"
    )
    again = problem(client.delete(f"/v1/jobs/{accepted['job_id']}"), 409)
    assert again["detail"] == (
        f"job {accepted['job_id']!r} has already ended (cancelled); there is nothing to cancel"
    )


def test_cancelling_a_running_solve_stops_it_at_its_next_progress_report(
    held: tuple[TestClient, HeldExecutor], monkeypatch: pytest.MonkeyPatch
) -> None:
    client, executor = held
    accepted = _policy(client, _model(client), xi=[0.0, 1.0, 2.0])
    executor.context = WorkerContext(**{**executor.context.__dict__, "progress_interval": 0.0})
    original = Store.start_job

    def start_then_cancel(self: Store, job_id: str) -> bool:
        started = original(self, job_id)
        client.delete(f"/v1/jobs/{job_id}")
        return started

    monkeypatch.setattr(Store, "start_job", start_then_cancel)
    executor.release()
    job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
    assert job["status"] == "cancelled"
    assert job["started_at"] is not None
    assert client.get(f"/v1/policies/{accepted['id']}/status").json()["status"] == "failed"


def test_a_solve_reports_progress_iteration_and_residual(
    held: tuple[TestClient, HeldExecutor], monkeypatch: pytest.MonkeyPatch
) -> None:
    client, executor = held
    accepted = _policy(client, _model(client))
    executor.context = WorkerContext(**{**executor.context.__dict__, "progress_interval": 0.0})
    seen: list[tuple[float, int | None, float | None]] = []
    original = Store.report_progress

    def spy(self: Store, job_id: str, p: float, it: int | None, res: float | None) -> bool:
        seen.append((p, it, res))
        return original(self, job_id, p, it, res)

    monkeypatch.setattr(Store, "report_progress", spy)
    executor.release()
    assert seen
    fractions = [p for p, _, _ in seen]
    assert fractions == sorted(fractions)
    assert all(0.0 <= p <= 1.0 for p in fractions)
    assert any(it is not None and it > 0 and res is not None for _, it, res in seen)
    job = client.get(f"/v1/jobs/{accepted['job_id']}").json()
    assert (job["status"], job["progress"]) == ("succeeded", 1.0)
    assert job["iteration"] is not None


def test_jobs_are_listed_in_pages(held: tuple[TestClient, HeldExecutor]) -> None:
    client, _ = held
    model_id = _model(client)
    ids = [_policy(client, model_id)["job_id"] for _ in range(3)]
    page = client.get("/v1/jobs", params={"offset": 1, "limit": 1}).json()
    assert page["count"] == 3
    assert [j["id"] for j in page["data"]] == [ids[1]]
    body = problem(client.get("/v1/jobs", params={"limit": 0}), 422)
    assert body["detail"] == "query.limit: Input should be greater than or equal to 1"


def test_a_solve_runs_in_the_real_process_pool(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, executor="process", workers=1)
    with TestClient(create_app(settings)) as client:
        accepted = _policy(client, _model(client))
        job = wait_job(client, accepted["job_id"], timeout=60.0)
        assert job["status"] == "succeeded", job
        report = client.get(f"/v1/policies/{accepted['id']}").json()
        assert [s["xi"] for s in report["solutions"]] == [1.0]


def test_a_large_upload_and_fit_run_as_jobs(tmp_path: Path) -> None:
    settings = make_settings(tmp_path, inline_bytes=10, inline_rows=10)
    with TestClient(create_app(settings)) as client:
        response = upload(client, chain_log(episodes=3, steps=10))
        assert response.status_code == 202
        ds = response.json()
        assert (ds["status"], ds["summary"]) == ("processing", None)
        assert wait_job(client, ds["job_id"])["status"] == "succeeded"
        ready = client.get(f"/v1/datasets/{ds['id']}").json()
        assert (ready["status"], ready["summary"]["rows"]) == ("ready", 30)
        response = client.post(
            "/v1/models", json={"dataset_id": ds["id"], "grid": GRID, "estimator": ESTIMATOR}
        )
        assert response.status_code == 202
        md = response.json()
        assert wait_job(client, md["job_id"])["status"] == "succeeded"
        assert client.get(f"/v1/models/{md['id']}").json()["summary"]["cells"] == 4


def test_a_bad_log_parsed_as_a_job_fails_with_the_readers_problem(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path, inline_bytes=1))) as client:
        ds = upload(client, b"episode,t,x,a,r\n0,0,zero,1,1\n").json()
        job = wait_job(client, ds["job_id"])
        assert job["status"] == "failed"
        assert job["error"]["title"] == "Unreadable log"
        assert job["error"]["status"] == 422
        failed = client.get(f"/v1/datasets/{ds['id']}").json()
        assert (failed["status"], failed["error"]) == ("failed", job["error"])
        body = problem(client.post("/v1/models", json={"dataset_id": ds["id"], "grid": GRID}), 409)
        assert body["detail"].startswith(f"dataset {ds['id']!r} failed (")


def test_a_job_the_executor_refuses_fails_instead_of_waiting_forever(
    held: tuple[TestClient, HeldExecutor], monkeypatch: pytest.MonkeyPatch
) -> None:
    client, executor = held
    model_id = _model(client)

    def refuse(job_id: str) -> None:
        raise RuntimeError("pool is gone")

    monkeypatch.setattr(executor, "submit", refuse)
    with TestClient(client.app, raise_server_exceptions=False) as quiet:
        response = quiet.post("/v1/policies", json={"model_id": model_id, "gamma": 0.9, "xi": 1.0})
        body = problem(response, 500)
        assert body["detail"] == (
            "an unexpected error occurred; it has been logged, please report it"
        )
        (policy,) = quiet.get("/v1/policies").json()["data"]
        assert policy["status"] == "failed"
        job = quiet.get(f"/v1/jobs/{policy['job_id']}").json()
        assert (job["status"], job["error"]["status"]) == ("failed", 500)


def test_artifacts_of_a_policy_deleted_while_it_was_solved_are_removed(
    held: tuple[TestClient, HeldExecutor], monkeypatch: pytest.MonkeyPatch
) -> None:
    import service.tasks as tasks

    client, executor = held
    accepted = _policy(client, _model(client))
    solve = tasks.solve_policy

    def solve_then_delete(*args: Any) -> dict[str, Any]:
        summary = solve(*args)
        executor.store.delete([accepted["id"]])
        return summary

    monkeypatch.setattr(tasks, "solve_policy", solve_then_delete)
    executor.release()
    assert client.get(f"/v1/jobs/{accepted['job_id']}").json()["status"] == "succeeded"
    assert not (executor.context.data_dir / "policies" / accepted["id"]).exists()
    problem(client.get(f"/v1/policies/{accepted['id']}"), 404)


def test_a_model_of_a_dataset_still_being_parsed_is_409(tmp_path: Path) -> None:
    app = create_app(make_settings(tmp_path, inline_bytes=1))
    app.state.executor.shutdown()
    app.state.executor = HeldExecutor(app.state.context)
    with TestClient(app) as client:
        ds = upload(client, chain_log(episodes=2, steps=5)).json()
        response = client.post("/v1/models", json={"dataset_id": ds["id"], "grid": GRID})
        body = problem(response, 409)
        assert body["detail"] == (
            f"dataset {ds['id']!r} is still being processed (job {ds['job_id']!r}); poll "
            f"GET /v1/jobs/{ds['job_id']} and retry to fit a model on it when it has succeeded"
        )
        assert response.headers["retry-after"] == "1"
        app.state.executor.release()
        ok = client.post("/v1/models", json={"dataset_id": ds["id"], "grid": GRID})
        assert ok.status_code == 201, ok.text
