"""A second ``sigmaq serve`` on a live server's data directory refuses and changes nothing.

Two real processes (issue 12, item 7): the first has a solve running and an upload streaming
in; the second, started on the same data directory (and the same port, so it would also fail
to bind), must exit with code 4 and one line naming the directory, before restart recovery
could fail the running job or delete the partial upload.
"""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

from tests.service._server import API_KEY, REPO_ROOT, running_server, serve_command
from tests.service.test_crash import (
    ESTIMATOR,
    SLOW_GRID,
    SLOW_LOG,
    artifacts_sizes,
    fit,
    post_solve,
    synthetic_csv,
    until,
    upload,
)

EXIT_DATA_DIR_IN_USE = 4


def test_a_second_server_on_the_same_data_dir_exits_4_and_changes_nothing(
    tmp_path: Path,
) -> None:
    data_dir = tmp_path / "data"
    env = {"SIGMAQ_WORKERS": "1"}
    log_path = tmp_path / "first.log"
    with (
        running_server(data_dir, log_path=log_path, env=env) as first,
        first.client(timeout=60.0) as client,
    ):
        dataset = upload(client, synthetic_csv(), SLOW_LOG)
        model_id = fit(client, dataset["id"], SLOW_GRID, ESTIMATOR)
        solve = post_solve(client, model_id, xi=1.0, gamma=0.999, method="full")

        def running() -> bool:
            job = client.get(f"/v1/jobs/{solve['job_id']}").json()
            return bool(job["status"] == "running")

        until(running, "the solve to run")
        known = set(artifacts_sizes(data_dir))
        release = threading.Event()
        answers: list[httpx.Response | BaseException] = []
        sender = threading.Thread(
            target=_slow_upload, args=(first.base_url, release, answers), daemon=True
        )
        sender.start()
        try:

            def partial() -> bool:
                return any(p not in known for p in artifacts_sizes(data_dir))

            until(partial, "the upload to reach the data dir")
            files_before = set(artifacts_sizes(data_dir))
            second = subprocess.run(
                serve_command(port=first.port, data_dir=data_dir),
                cwd=REPO_ROOT,
                env={**os.environ, "PYTHONPATH": str(REPO_ROOT), "SIGMAQ_API_KEYS": API_KEY},
                capture_output=True,
                text=True,
                timeout=60,
                check=False,
            )
            job = client.get(f"/v1/jobs/{solve['job_id']}").json()
            files_after = set(artifacts_sizes(data_dir))
        finally:
            release.set()
            sender.join(timeout=60)
        assert second.returncode == EXIT_DATA_DIR_IN_USE, second.stderr
        lines = second.stderr.strip().splitlines()
        assert lines == [
            f"sigmaq: error: data directory {str(data_dir)!r} is in use by another sigmaq "
            f"server (pid {first.process.pid}); stop it or choose another --data-dir"
        ]
        # The second server must not have run restart recovery on the first one's job: it is
        # still running, or it finished on its own (on a quiet machine the solve can end
        # before the second process is up); never "failed" as interrupted by a restart.
        assert job["status"] in ("running", "succeeded"), job
        assert files_before <= files_after
        assert len(answers) == 1
        answer = answers[0]
        assert isinstance(answer, httpx.Response), answer
        assert answer.status_code in (201, 202), answer.text  # parsed inline or as a job
        end = until(lambda: _ended(client, solve["job_id"]), "the solve to end", timeout=120.0)
        assert end["status"] == "succeeded", end


def _ended(client: httpx.Client, job_id: str) -> dict[str, object] | None:
    job: dict[str, object] = client.get(f"/v1/jobs/{job_id}").json()
    return None if job["status"] in ("queued", "running") else job


def _slow_upload(
    base_url: str, release: threading.Event, answers: list[httpx.Response | BaseException]
) -> None:
    """POST a log whose rows trickle in until ``release`` is set, then close the body."""
    boundary = "lock-test-boundary"

    def body() -> Iterator[bytes]:
        yield (
            f'--{boundary}\r\nContent-Disposition: form-data; name="spec"\r\n\r\n'
            f"{json.dumps(SLOW_LOG)}\r\n--{boundary}\r\n"
            'Content-Disposition: form-data; name="file"; filename="log.csv"\r\n'
            "Content-Type: text/csv\r\n\r\nepisode,x,y,a,r\n"
        ).encode()
        row = b"0,0.5,0.5,1,0.0\n" * 1_000
        while not release.is_set():
            yield row
            time.sleep(0.01)
        yield f"\r\n--{boundary}--\r\n".encode()

    try:
        with httpx.Client(
            base_url=base_url, headers={"Authorization": f"Bearer {API_KEY}"}, timeout=60.0
        ) as client:
            answers.append(
                client.post(
                    "/v1/datasets",
                    content=body(),
                    headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
                )
            )
    except httpx.HTTPError as err:
        answers.append(err)
