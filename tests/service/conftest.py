from __future__ import annotations

import io
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient

from service.main import create_app
from service.settings import Settings

N_STATES = 4
GAMMA = 0.9
LOG_SPEC: dict[str, Any] = {
    "format": "csv",
    "state": ["x"],
    "action": "a",
    "reward": "r",
    "episode": "episode",
    "time": "t",
}
GRID: dict[str, Any] = {"dims": [{"name": "x", "kind": "discrete", "values": [0, 1, 2, 3]}]}
ESTIMATOR: dict[str, Any] = {"transitions": {"kind": "dirichlet", "alpha": 0.0}}


def chain_log(episodes: int = 12, steps: int = 40, seed: int = 7) -> str:
    """A 4-state chain under a uniform random behaviour policy, as CSV text.

    Action 1 moves right with probability 0.8 (else stays), action 0 moves left with 0.8;
    the reward is 1 on arriving in (or staying at) state 3, else 0, plus a little noise.
    """
    rng = np.random.default_rng(seed)
    lines = ["episode,t,x,a,r"]
    for e in range(episodes):
        x = int(rng.integers(0, N_STATES))
        for k in range(steps):
            a = int(rng.integers(0, 2))
            move = (1 if a == 1 else -1) if rng.random() < 0.8 else 0
            nx = min(max(x + move, 0), N_STATES - 1)
            r = (1.0 if nx == N_STATES - 1 else 0.0) + 0.1 * float(rng.standard_normal())
            lines.append(f"{e},{k * 0.5:.1f},{x},{a},{r:.6f}")
            x = nx
    return "\n".join(lines) + "\n"


def value_iteration(log: str, gamma: float) -> np.ndarray:
    """Q of the maximum-likelihood MDP of the log, by plain value iteration (shape (S, A))."""
    df = pd.read_csv(io.StringIO(log))
    df["nx"] = df.groupby("episode")["x"].shift(-1)
    df = df.dropna(subset=["nx"])
    df["nx"] = df["nx"].astype(int)
    n = np.zeros((N_STATES, 2, N_STATES))
    rsum = np.zeros((N_STATES, 2, N_STATES))
    for row in df.itertuples():
        n[row.x, row.a, row.nx] += 1
        rsum[row.x, row.a, row.nx] += row.r
    p = n / n.sum(axis=2, keepdims=True)
    r_mean = np.where(n > 0, rsum / np.maximum(n, 1), 0.0)
    expected_r = (p * r_mean).sum(axis=2)
    q = np.zeros((N_STATES, 2))
    for _ in range(5000):
        q = expected_r + gamma * p @ q.max(axis=1)
    return q


def make_settings(data_dir: Path, **overrides: Any) -> Settings:
    # TestClient sends "Host: testserver", a name a key-less service refuses by default.
    values: dict[str, Any] = {
        "data_dir": data_dir,
        "executor": "thread",
        "workers": 2,
        "allowed_hosts": ["testserver"],
    }
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture(scope="module")
def client(data_dir: Path) -> Iterator[TestClient]:
    with TestClient(create_app(make_settings(data_dir))) as c:
        yield c


def upload(
    client: TestClient,
    content: str | bytes,
    spec: dict[str, Any] | str | None = None,
    *,
    headers: dict[str, str] | None = None,
) -> Any:
    spec_text = spec if isinstance(spec, str) else json.dumps(spec or LOG_SPEC)
    body = content.encode() if isinstance(content, str) else content
    return client.post(
        "/v1/datasets",
        files={"file": ("plant log.csv", body, "text/csv")},
        data={"spec": spec_text},
        headers=headers,
    )


def wait_job(client: TestClient, job_id: str, timeout: float = 30.0) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job: dict[str, Any] = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")
        time.sleep(0.02)


def problem(response: Any, status: int) -> dict[str, Any]:
    """The problem+json body of an error response, after checking its status and type."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body: dict[str, Any] = response.json()
    assert body["status"] == status
    assert body["type"].startswith("urn:sigmaq:problem:")
    assert set(body) >= {"type", "title", "status", "detail"}
    return body
