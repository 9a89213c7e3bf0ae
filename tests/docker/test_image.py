"""The image built by docker/build.sh on a debootstrapped base, run for real with ``docker run``.

One container on one named volume serves the module; the tests run in file order, the last two
restart it and then replace it by a new container on the same volume. Its port is published on
127.0.0.1 only. Without a Docker engine the tests are skipped, saying so, except under CI=true
where that is a failure (``.ci/run`` installs and starts the engine).
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.docker._engine import (
    API_KEY,
    container_endpoint,
    docker,
    remove_container,
    run,
    unique_name,
    wait_healthy,
)
from tests.docker._flow import Table1, read_table1, run_table1

# The first test of the session waits for the image build (cold: debootstrap, the wheelhouse
# and the image, about 5 minutes on 2 shared cores), longer than the suite's 300 s default.
pytestmark = pytest.mark.timeout(1800)

# The image's HEALTHCHECK command with a 1 s interval instead of 30 s, so that the test need
# not wait half a minute for the first probe; the command is the image's own.
HEALTH_INTERVAL = "1s"


def start(image: str, name: str, volume: str) -> None:
    """Start the image as container ``name`` with a key, its data on ``volume``."""
    docker(
        "run", "--detach", "--name", name,
        "--publish", "127.0.0.1::8000",
        "--env", f"SIGMAQ_API_KEYS={API_KEY}",
        "--env", "SIGMAQ_WORKERS=1",
        "--volume", f"{volume}:/data",
        "--health-interval", HEALTH_INTERVAL,
        image,
    )  # fmt: skip


@pytest.fixture(scope="module")
def volume() -> Iterator[str]:
    name = docker("volume", "create", unique_name())
    yield name
    run(["docker", "volume", "rm", "--force", name], check=False)


@pytest.fixture(scope="module")
def container(image: str, volume: str) -> Iterator[str]:
    name = unique_name()
    start(image, name, volume)
    try:
        container_endpoint(name).wait_healthz()
        yield name
    finally:
        remove_container(name)


@pytest.fixture(scope="module")
def table1(container: str) -> Table1:
    with container_endpoint(container).client() as client:
        return run_table1(client)


def test_without_api_keys_the_container_refuses_to_start(image: str) -> None:
    result = run(["docker", "run", "--rm", image], check=False, timeout=60)
    assert result.returncode != 0
    assert "refusing to bind to '0.0.0.0' without API keys" in result.stdout + result.stderr


def test_the_server_runs_as_the_unprivileged_user(container: str) -> None:
    assert docker("exec", container, "id", "-u") != "0"
    # PID 1 is the server itself (no shell wrapper): its real and effective uid are not root.
    status = docker("exec", container, "cat", "/proc/1/status")
    uids = next(line for line in status.splitlines() if line.startswith("Uid:")).split()[1:]
    assert "0" not in uids
    assert "sigmaq" in docker("exec", container, "cat", "/proc/1/cmdline")


def test_healthz_answers_and_a_request_without_the_key_gets_401(container: str) -> None:
    endpoint = container_endpoint(container)
    with endpoint.client(key=None) as anonymous:
        assert anonymous.get("/healthz").json()["status"] == "ok"
        refused = anonymous.get("/v1/datasets")
    assert refused.status_code == 401
    with endpoint.client(key="not-the-key") as wrong:
        assert wrong.get("/v1/datasets").status_code == 401


def test_the_table1_example_flows_from_upload_to_act(table1: Table1) -> None:
    # run_table1 checked each step; the policy is the paper's stochastic one at ξ = 1.
    assert len(table1.table) == 2
    assert all(0.0 < p < 1.0 for row in table1.table for p in row["probs"])


def test_the_html_report_renders_in_the_container(container: str, table1: Table1) -> None:
    # The report draws its plots with matplotlib, as the unprivileged user.
    with container_endpoint(container).client() as client:
        response = client.get(f"/v1/policies/{table1.policy_id}/report.html")
    assert response.status_code == 200, response.text
    assert response.headers["content-type"].startswith("text/html")
    assert "<svg" in response.text


def test_the_healthcheck_turns_healthy(container: str) -> None:
    assert wait_healthy(container) == "healthy"


def test_the_data_survives_a_restart(container: str, table1: Table1) -> None:
    docker("restart", container, timeout=60)
    endpoint = container_endpoint(container)
    endpoint.wait_healthz()
    with endpoint.client() as client:
        again = read_table1(client, table1.dataset_id, table1.model_id, table1.policy_id)
    assert again.table == table1.table
    assert again.act == table1.act


def test_a_new_container_on_the_same_volume_has_the_data(
    image: str, container: str, volume: str, table1: Table1
) -> None:
    docker("stop", container, timeout=60)
    successor = unique_name()
    start(image, successor, volume)
    try:
        endpoint = container_endpoint(successor)
        endpoint.wait_healthz()
        with endpoint.client() as client:
            again = read_table1(client, table1.dataset_id, table1.model_id, table1.policy_id)
            listed = client.get("/v1/datasets").json()
    finally:
        remove_container(successor)
    assert again.table == table1.table
    assert table1.dataset_id in [d["id"] for d in listed["data"]]
