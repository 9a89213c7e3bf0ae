"""docker/compose.cluster.yaml: checked by the compose tool, then started for real.

The file is first read back from ``config`` (no engine needed), so a renamed variable or a
missing service fails with a clear message. Then the deployment runs on the images that
docker/build.sh made (SigmaQ with the ``dask`` extra; PostgreSQL from Debian's package): two
API nodes, PostgreSQL, a Dask scheduler and two workers. The Table 1 flow uploads on node 1,
fits and solves through node 2, and reads and acts on both; the scheduler's own log shows the
jobs ran as its tasks. The project gets a fresh name (new volumes) and free loopback ports;
``down --volumes`` removes everything at the end.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import yaml

from tests.docker._engine import API_KEY, Endpoint, compose_command, run, unique_name
from tests.docker._flow import read_table1, run_table1
from tests.service._server import REPO_ROOT, free_port

# The first Docker test of the session may wait for the image builds (cold: two debootstraps,
# the wheelhouse and the images), longer than the suite's 300 s default.
pytestmark = pytest.mark.timeout(1800)

CLUSTER_FILE = REPO_ROOT / "docker" / "compose.cluster.yaml"
ENV = {"SIGMAQ_API_KEYS": "k1", "POSTGRES_PASSWORD": "pw", "SIGMAQ_IMAGE": "sigmaq:test"}
NODES = ("api-1", "api-2")
WORKERS = ("worker-1", "worker-2")


def compose(project: str) -> list[str]:
    """The compose command line for ``project`` and docker/compose.cluster.yaml."""
    return [*compose_command(), "--project-name", project, "--file", str(CLUSTER_FILE)]


def config(env: dict[str, str], unset: list[str] | None = None) -> subprocess.CompletedProcess[str]:
    """``compose config`` of the file under ``env``, less the variables in ``unset``."""
    return run([*compose("sq-cluster"), "config"], env=env, unset=unset or [], check=False)


def test_the_cluster_file_has_two_api_nodes_postgres_a_scheduler_and_two_workers() -> None:
    result = config(ENV)
    assert result.returncode == 0, result.stderr
    services = yaml.safe_load(result.stdout)["services"]
    assert sorted(services) == ["api-1", "api-2", "postgres", "scheduler", "worker-1", "worker-2"]
    for name in NODES:
        env = services[name]["environment"]
        assert env["SIGMAQ_EXECUTOR"] == "dask"
        assert env["SIGMAQ_DASK_SCHEDULER"] == "tcp://scheduler:8786"
        assert env["SIGMAQ_DATABASE_URL"] == "postgresql://sigmaq:pw@postgres:5432/sigmaq"
        assert env["SIGMAQ_NODE_ID"] == name
        assert services[name]["image"] == "sigmaq:test"
    ports = {services[n]["ports"][0] for n in NODES}
    assert len(ports) == 2
    # A job's worker reads and writes the data directory the node named: one volume, one path.
    for name in (*NODES, *WORKERS):
        assert [str(v).split(":")[:2] for v in services[name]["volumes"]] == [["data", "/data"]]
    for name in WORKERS:
        command = [*services[name]["entrypoint"], *services[name]["command"]]
        assert command[:3] == ["dask", "worker", "tcp://scheduler:8786"]
        assert command[command.index("--nthreads") + 1] == "1"
        assert services[name]["image"] == "sigmaq:test"
    assert services["scheduler"]["command"][:3] == ["scheduler", "--port", "8786"]


def test_the_cluster_file_refuses_to_start_without_keys_or_database_password() -> None:
    for missing in ("SIGMAQ_API_KEYS", "POSTGRES_PASSWORD"):
        env = {k: v for k, v in ENV.items() if k != missing}
        result = config(env, unset=[missing])
        assert result.returncode != 0
        assert f"set {missing}" in result.stdout + result.stderr


def test_the_images_dask_reads_the_worker_configuration(image: str) -> None:
    # docker/dask.yaml, as service.dask_worker.WORKER_CONFIG sets it for the tests' clusters.
    probe = (
        "import dask.config, distributed; print(dask.config.get('distributed.worker.profile."
        "enabled'), dask.config.get('distributed.nanny.pre-spawn-environ'))"
    )
    result = run(["docker", "run", "--rm", "--entrypoint", "python", image, "-c", probe])
    enabled, environ = result.stdout.strip().split(" ", 1)
    assert enabled == "False"
    assert "'MALLOC_TRIM_THRESHOLD_': None" in environ, environ


@dataclass
class Cluster:
    """A started cluster project: its compose command, environment and the two nodes."""

    command: list[str]
    env: dict[str, str]
    nodes: tuple[Endpoint, Endpoint]

    def exec(self, service: str, *args: str) -> str:
        """Run ``args`` in ``service``'s container; its standard output."""
        argv = [*self.command, "exec", "-T", service, *args]
        return run(argv, env=self.env, timeout=120).stdout


@pytest.fixture(scope="module")
def cluster(image: str, postgres_image: str) -> Iterator[Cluster]:
    project = unique_name()
    ports = (free_port(), free_port())
    env = {
        "SIGMAQ_API_KEYS": API_KEY,
        "POSTGRES_PASSWORD": "test-password",
        "SIGMAQ_IMAGE": image,
        "SIGMAQ_POSTGRES_IMAGE": postgres_image,
        "SIGMAQ_HOST_PORT_1": str(ports[0]),
        "SIGMAQ_HOST_PORT_2": str(ports[1]),
    }
    command = compose(project)
    try:
        # compose waits for PostgreSQL's and the scheduler's health checks before the nodes.
        run([*command, "up", "--detach", "--no-build"], env=env, timeout=300)
        nodes = tuple(
            Endpoint(base_url=f"http://127.0.0.1:{port}", logs=[*command, "logs", name])
            for port, name in zip(ports, NODES, strict=True)
        )
        for node in nodes:
            node.wait_healthz()
        yield Cluster(command, env, (nodes[0], nodes[1]))
    finally:
        run([*command, "down", "--volumes", "--timeout", "30"], env=env, check=False, timeout=180)


# What the scheduler remembers of the tasks that finished (its transition log), as JSON.
_FINISHED_TASKS = """
import json
from distributed import Client

def finished(dask_scheduler):
    return sorted({str(t[0]) for t in dask_scheduler.transition_log if t[2] == "memory"})

with Client("tcp://127.0.0.1:8786", timeout=30) as client:
    print(json.dumps({"workers": len(client.scheduler_info()["workers"]),
                      "finished": client.run_on_scheduler(finished)}))
"""


def test_upload_on_node_1_solve_on_node_2_on_the_cluster_and_act_on_both(
    cluster: Cluster,
) -> None:
    first, second = cluster.nodes
    with first.client() as on_1, second.client() as on_2:
        table1 = run_table1(on_1, other=on_2)
        again = read_table1(on_2, table1.dataset_id, table1.model_id, table1.policy_id)
        job_id = on_1.get(f"/v1/policies/{table1.policy_id}/status").json()["job_id"]
    assert again.table == table1.table
    assert again.act == table1.act
    seen = json.loads(cluster.exec("scheduler", "python", "-c", _FINISHED_TASKS))
    assert seen["workers"] == 2
    assert f"sigmaq-job-{job_id}" in seen["finished"], seen
