"""docker/compose.cluster.yaml, checked by the compose tool itself (``config``; no engine needed).

Starting the cluster for real needs the PostgreSQL store and the Dask executor of the other
branches; here the file is validated and its wiring (the settings each service gets) is read
from the tool's resolved output, so a renamed variable or a missing service fails.
"""

from __future__ import annotations

import yaml

from tests.docker._engine import compose_command, run
from tests.service._server import REPO_ROOT

CLUSTER_FILE = REPO_ROOT / "docker" / "compose.cluster.yaml"
ENV = {"SIGMAQ_API_KEYS": "k1", "POSTGRES_PASSWORD": "pw", "SIGMAQ_IMAGE": "sigmaq:test"}


def config(env: dict[str, str], unset: list[str] | None = None):
    command = [*compose_command(), "--project-name", "sq-cluster", "--file", str(CLUSTER_FILE)]
    return run([*command, "config"], env=env, unset=unset or [], check=False)


def test_the_cluster_file_has_two_api_nodes_postgres_a_scheduler_and_two_workers() -> None:
    result = config(ENV)
    assert result.returncode == 0, result.stderr
    services = yaml.safe_load(result.stdout)["services"]
    assert sorted(services) == ["api-1", "api-2", "postgres", "scheduler", "worker-1", "worker-2"]
    for name in ("api-1", "api-2"):
        env = services[name]["environment"]
        assert env["SIGMAQ_EXECUTOR"] == "dask"
        assert env["SIGMAQ_DASK_SCHEDULER"] == "tcp://scheduler:8786"
        assert env["SIGMAQ_DATABASE_URL"] == "postgresql://sigmaq:pw@postgres:5432/sigmaq"
        assert env["SIGMAQ_ARTIFACTS_URL"] == "file:///artifacts"
        assert services[name]["image"] == "sigmaq:test"
    ports = {services[n]["ports"][0] for n in ("api-1", "api-2")}
    assert len(ports) == 2
    # Every process that writes or reads artifacts mounts the one shared volume there.
    for name in ("api-1", "api-2", "worker-1", "worker-2"):
        assert any(str(v).startswith("artifacts:/artifacts") for v in services[name]["volumes"])
        assert services[name].get("environment", {}).get("SIGMAQ_ARTIFACTS_URL") == (
            "file:///artifacts"
        )
    for name in ("worker-1", "worker-2"):
        assert "tcp://scheduler:8786" in services[name]["entrypoint"]


def test_the_cluster_file_refuses_to_start_without_keys_or_database_password() -> None:
    for missing in ("SIGMAQ_API_KEYS", "POSTGRES_PASSWORD"):
        env = {k: v for k, v in ENV.items() if k != missing}
        result = config(env, unset=[missing])
        assert result.returncode != 0
        assert f"set {missing}" in result.stdout + result.stderr
