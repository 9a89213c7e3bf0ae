"""docker/compose.yaml started for real, on the image built by docker/build.sh.

The project gets a fresh name, so its volume (``<project>_sigmaq-data``) is new, and a free
loopback port; ``down --volumes`` removes both at the end. The compose tool is the
``docker compose`` plugin when present, else Debian's ``docker-compose``.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.docker._engine import (
    API_KEY,
    Endpoint,
    compose_command,
    run,
    unique_name,
)
from tests.docker._flow import run_table1
from tests.service._server import REPO_ROOT, free_port

# The first test of the session waits for the image build (cold: debootstrap, the wheelhouse
# and the image, about 5 minutes on 2 shared cores), longer than the suite's 300 s default.
pytestmark = pytest.mark.timeout(1800)

COMPOSE_FILE = REPO_ROOT / "docker" / "compose.yaml"


def compose(project: str) -> list[str]:
    """The compose command line for ``project`` and docker/compose.yaml."""
    return [*compose_command(), "--project-name", project, "--file", str(COMPOSE_FILE)]


@pytest.fixture(scope="module")
def service(image: str) -> Iterator[tuple[list[str], Endpoint, dict[str, str]]]:
    project = unique_name()
    port = free_port()
    env = {"SIGMAQ_API_KEYS": API_KEY, "SIGMAQ_IMAGE": image, "SIGMAQ_HOST_PORT": str(port)}
    command = compose(project)
    try:
        run([*command, "up", "--detach", "--no-build"], env=env, timeout=180)
        endpoint = Endpoint(base_url=f"http://127.0.0.1:{port}", logs=[*command, "logs"])
        endpoint.wait_healthz()
        yield command, endpoint, env
    finally:
        run([*command, "down", "--volumes", "--timeout", "30"], env=env, check=False, timeout=180)


def test_compose_refuses_to_start_without_api_keys(image: str) -> None:
    result = run(
        [*compose(unique_name()), "config"],
        env={"SIGMAQ_IMAGE": image},
        unset=["SIGMAQ_API_KEYS"],
        check=False,
    )
    assert result.returncode != 0
    assert "set SIGMAQ_API_KEYS" in result.stdout + result.stderr


def test_the_table1_example_flows_through_the_compose_service(
    service: tuple[list[str], Endpoint, dict[str, str]],
) -> None:
    command, endpoint, env = service
    with endpoint.client(key=None) as anonymous:
        assert anonymous.get("/v1/datasets").status_code == 401
    with endpoint.client() as client:
        table1 = run_table1(client)
    assert len(table1.act) == 2
    # Still the one container it started (the HEALTHCHECK is tested on the image itself).
    container = run([*command, "ps", "--quiet", "sigmaq"], env=env).stdout.strip()
    assert run(["docker", "inspect", "--format", "{{.RestartCount}}", container]).stdout == "0\n"
