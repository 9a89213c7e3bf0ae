"""Drive the Docker engine through its command line, for the image and compose tests.

Every call is bounded in time and raises with the engine's own words on failure. Ports are
published on 127.0.0.1 only. Nothing here builds anything by itself: the session fixture in
``conftest.py`` calls ``docker/build.sh``, the supported build path.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass

import httpx
import pytest

CALL_TIMEOUT_S = 120.0
START_TIMEOUT_S = 90.0
API_KEY = "docker-test-key"


def require_engine() -> None:
    """Skip the calling test when no Docker engine is reachable; fail instead when CI=true.

    CI installs and starts the engine (``.ci/run``), so a missing engine there is a broken
    CI, not a machine without Docker.
    """
    reason = _missing_engine()
    if reason is None:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}; CI=true requires the Docker tests to run (see .ci/run)")
    pytest.skip(reason)


def _missing_engine() -> str | None:
    if shutil.which("docker") is None:
        return "no Docker engine: the docker command is not installed"
    try:
        result = subprocess.run(
            ["docker", "info", "--format", "{{.ServerVersion}}"],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return "no Docker engine: `docker info` did not answer within 30 s"
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ["(no message)"])[-1]
        return f"no Docker engine reachable: `docker info` says {last}"
    return None


def run(
    args: Sequence[str],
    *,
    timeout: float = CALL_TIMEOUT_S,
    env: dict[str, str] | None = None,
    unset: Sequence[str] = (),
    check: bool = True,
) -> subprocess.CompletedProcess[str]:
    """Run a command (``docker ...``, ``docker-compose ...``) with a bound on its time.

    Its environment is this process's, plus ``env``, less the variables named in ``unset``.

    Raises:
        AssertionError: ``check`` is set and the command exited non-zero; the message holds
            its output.
    """
    result = subprocess.run(
        list(args),
        capture_output=True,
        text=True,
        timeout=timeout,
        env={k: v for k, v in {**os.environ, **(env or {})}.items() if k not in unset},
        check=False,
    )
    if check and result.returncode != 0:
        msg = f"{' '.join(args)} exited {result.returncode}:\n{result.stdout}\n{result.stderr}"
        raise AssertionError(msg)
    return result


def docker(*args: str, timeout: float = CALL_TIMEOUT_S) -> str:
    """``docker ARGS``; its standard output, stripped."""
    return run(["docker", *args], timeout=timeout).stdout.strip()


def unique_name() -> str:
    """A fresh name for a container, volume or compose project of one test run."""
    return f"sigmaq-test-{uuid.uuid4().hex[:12]}"


def remove_container(name: str) -> None:
    """Remove a container whatever its state; no error when it does not exist."""
    run(["docker", "rm", "--force", name], check=False)


def dangling_images() -> set[str]:
    """IDs of the untagged images that no other image builds on (what a build leaves behind)."""
    return set(docker("images", "--quiet", "--no-trunc", "--filter", "dangling=true").split())


def compose_command() -> list[str]:
    """The compose tool: the ``docker compose`` plugin when present, else ``docker-compose``."""
    plugin = run(["docker", "compose", "version"], check=False)
    if plugin.returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose") is not None:
        return ["docker-compose"]
    reason = "no compose tool: neither `docker compose` nor docker-compose is installed"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{reason}; .ci/run installs docker-compose")
    pytest.skip(reason)


@dataclass
class Endpoint:
    """A service reachable on the loopback interface.

    Attributes:
        base_url: ``http://127.0.0.1:<port>``.
        logs: How to fetch the service's output, for failure messages.
    """

    base_url: str
    logs: Sequence[str]

    def client(self, *, key: str | None = API_KEY) -> httpx.Client:
        """An httpx client for the service, carrying ``key`` (none when ``key`` is None)."""
        headers = {} if key is None else {"X-API-Key": key}
        return httpx.Client(base_url=self.base_url, headers=headers, timeout=30.0)

    def wait_healthz(self) -> None:
        """Wait until ``/healthz`` answers 200.

        Raises:
            AssertionError: It did not within ``START_TIMEOUT_S``; the message holds the logs.
        """
        deadline = time.monotonic() + START_TIMEOUT_S
        last = "no answer"
        while time.monotonic() < deadline:
            try:
                response = httpx.get(f"{self.base_url}/healthz", timeout=5.0)
            except httpx.TransportError as err:
                last = repr(err)
            else:
                if response.status_code == 200:
                    return
                last = f"{response.status_code} {response.text[:200]}"
            time.sleep(0.25)
        output = run(self.logs, check=False)
        msg = f"/healthz at {self.base_url} not 200 after {START_TIMEOUT_S} s ({last}):\n"
        raise AssertionError(msg + output.stdout[-3000:] + output.stderr[-3000:])


def container_endpoint(name: str) -> Endpoint:
    """The endpoint of container ``name``'s port 8000, published on 127.0.0.1.

    Asked again after each start: a restart may publish the port on another host port.
    """
    published = docker("port", name, "8000/tcp").splitlines()[0]
    host, _, port = published.rpartition(":")
    assert host == "127.0.0.1", published
    return Endpoint(base_url=f"http://127.0.0.1:{port}", logs=["docker", "logs", name])


def wait_healthy(name: str) -> str:
    """Wait until the image's HEALTHCHECK reports container ``name`` healthy; return the status.

    Raises:
        AssertionError: It was not healthy within ``START_TIMEOUT_S``.
    """
    deadline = time.monotonic() + START_TIMEOUT_S
    status = ""
    while time.monotonic() < deadline:
        status = docker("inspect", "--format", "{{.State.Health.Status}}", name)
        if status == "healthy":
            return status
        time.sleep(0.5)
    log = docker("inspect", "--format", "{{json .State.Health.Log}}", name)
    msg = f"container {name} is {status!r} after {START_TIMEOUT_S} s: {log}"
    raise AssertionError(msg)
