"""Throughput and latency of ``POST /v1/policies/{id}/act`` under concurrent load.

One ``sigmaq serve`` process (one uvicorn worker, one job worker) on a loopback port, a
policy solved from an example, then a closed-loop load of ``--connections`` keep-alive
connections for ``--duration`` seconds each against

* ``GET /healthz`` (the baseline: the cost of the HTTP stack alone) and
* ``POST /v1/policies/{id}/act`` with one state (the target: ≥ 2,000 req/s, p99 ≤ 20 ms).

The load generator is ``wrk`` (install it with ``apt-get install -y wrk``), pinned to one
core and the server to the other, so the two do not fight over the 2 cores; without ``wrk``
an asyncio raw-HTTP/1.1 client in a separate process takes its place (it is slower than wrk,
so its figures are a lower bound of the server's). The server's CPU time per request
(psutil, user + system) is printed beside each run: it depends much less than req/s on
what else the shared machine is running (though it too grows under contention). Run from
the repository root:

    .venv/bin/python bench/act_load.py [--duration 10] [--connections 8] [--example table1]

``--py-spy PATH`` (``pip install py-spy`` anywhere, e.g. in a scratch venv) also samples the
server while ``act`` is under load (only threads holding the GIL, i.e. Python CPU time) and
prints the share of the samples spent in each layer of the request path.
"""

from __future__ import annotations

import argparse
import asyncio
import csv
import dataclasses
import json
import multiprocessing
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import httpx
import psutil

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from tests.service._server import Server, running_server  # noqa: E402

# For the --py-spy breakdown: a sample is charged to the package of the function that was
# executing (its innermost frame), so the shares add up to 100 %.
PACKAGES = (
    "uvicorn",
    "h11",
    "httptools",
    "starlette",
    "fastapi",
    "anyio",
    "pydantic",
    "prometheus_client",
    "asyncio",
    "threading",
    "queue",
    "logging",
    "json",
    "service",
    "core",
    "numpy",
)

TARGET_RPS = 2000.0
TARGET_P99_MS = 20.0

WRK_SCRIPT = """
wrk.method = "{method}"
wrk.body = {body}
wrk.headers["Content-Type"] = "application/json"
wrk.headers["Authorization"] = "Bearer {key}"
done = function(summary, latency, requests)
  io.write(string.format(
    '@@{{"requests": %d, "duration_us": %d, "errors": %d, "non2xx": %d,'
    .. ' "p50_us": %d, "p90_us": %d, "p99_us": %d, "max_us": %d}}\\n',
    summary.requests, summary.duration,
    summary.errors.connect + summary.errors.read + summary.errors.write
      + summary.errors.timeout,
    summary.errors.status,
    latency:percentile(50), latency:percentile(90), latency:percentile(99), latency.max))
end
"""


@dataclass(frozen=True)
class Result:
    """Figures of one load run; latencies in milliseconds."""

    name: str
    requests: int
    seconds: float
    errors: int
    non2xx: int
    p50: float
    p90: float
    p99: float
    max: float
    server_cpu_s: float = 0.0

    @property
    def rps(self) -> float:
        return self.requests / self.seconds

    @property
    def cpu_ms(self) -> float:
        """Server CPU time (user + system) per request, in ms: independent of other load."""
        return 1e3 * self.server_cpu_s / max(self.requests, 1)

    def line(self) -> str:
        return (
            f"{self.name:<8} {self.rps:>9.0f} req/s  p50 {self.p50:6.2f} ms  "
            f"p90 {self.p90:6.2f} ms  p99 {self.p99:6.2f} ms  max {self.max:7.2f} ms  "
            f"errors {self.errors}  non-2xx {self.non2xx}  ({self.requests} requests; "
            f"server CPU {self.cpu_ms:.3f} ms/request → ≤ {1e3 / max(self.cpu_ms, 1e-9):.0f} "
            "req/s on one free core)"
        )


Runner = Callable[[Server, str, str, str, "str | None", argparse.Namespace], Result]


def prepare_policy(
    server: Server, example: str, method: str | None = None
) -> tuple[str, list[float]]:
    """Upload an example, fit its model, solve its policy; return the policy id and a state."""
    spec = json.loads((REPO_ROOT / "examples" / f"{example}.json").read_text())
    csv_path = REPO_ROOT / "examples" / f"{example}.csv"
    with csv_path.open(newline="") as fh:
        first = next(csv.DictReader(fh, delimiter=spec["log"].get("delimiter", ",")))
    state = [float(first[key]) for key in spec["log"]["state"]]
    with server.client(timeout=120.0) as client:
        with csv_path.open("rb") as fh:
            response = client.post(
                "/v1/datasets",
                files={"file": (csv_path.name, fh, "text/csv")},
                data={"spec": json.dumps(spec["log"])},
            )
        response.raise_for_status()
        dataset_id = response.json()["id"]
        response = client.post(
            "/v1/models",
            json={"dataset_id": dataset_id, "grid": spec["grid"], "estimator": spec["estimator"]},
        )
        response.raise_for_status()
        model_id = wait_ready(client, response.json(), "/v1/models/{}")
        solve = {**spec["solve"], **({} if method is None else {"method": method})}
        response = client.post("/v1/policies", json={"model_id": model_id, **solve})
        response.raise_for_status()
        policy_id = wait_ready(client, response.json(), "/v1/policies/{}")
        # One warm-up call, which must succeed before any load is measured.
        client.post(f"/v1/policies/{policy_id}/act", json={"state": state}).raise_for_status()
    return policy_id, state


def wait_ready(client: httpx.Client, created: dict[str, object], path: str) -> str:
    """Wait for the job that ``created`` names (if any) to succeed; return the resource id."""
    resource_id = str(created["id"])
    job_id = created.get("job_id")
    deadline = time.monotonic() + 300.0
    while job_id is not None and time.monotonic() < deadline:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] == "succeeded":
            break
        if job["status"] in ("failed", "cancelled"):
            raise RuntimeError(f"job {job_id} ended {job['status']}: {job}")
        time.sleep(0.1)
    client.get(path.format(resource_id)).raise_for_status()
    return resource_id


def run_wrk(
    server: Server, name: str, method: str, path: str, body: str | None, args: argparse.Namespace
) -> Result:
    lua = WRK_SCRIPT.format(
        method=method, body="nil" if body is None else json.dumps(body), key=server.api_key
    )
    with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as fh:
        fh.write(lua)
        script = fh.name
    try:
        command = [
            "wrk",
            "-t1",
            f"-c{args.connections}",
            f"-d{args.duration}s",
            "--timeout",
            "2s",
            "-s",
            script,
            f"{server.base_url}{path}",
        ]
        out = subprocess.run(
            command,
            capture_output=True,
            text=True,
            check=True,
            timeout=args.duration + 30,
            preexec_fn=lambda: pin(args.client_cpu),
        ).stdout
    finally:
        os.unlink(script)
    line = next(x for x in out.splitlines() if x.startswith("@@"))
    raw = json.loads(line[2:])
    return Result(
        name=name,
        requests=raw["requests"],
        seconds=raw["duration_us"] / 1e6,
        errors=raw["errors"],
        non2xx=raw["non2xx"],
        p50=raw["p50_us"] / 1e3,
        p90=raw["p90_us"] / 1e3,
        p99=raw["p99_us"] / 1e3,
        max=raw["max_us"] / 1e3,
    )


async def _raw_connection(
    port: int, request: bytes, stop_at: float, latencies: list[float], counts: list[int]
) -> None:
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    try:
        while time.perf_counter() < stop_at:
            start = time.perf_counter()
            writer.write(request)
            head = await reader.readuntil(b"\r\n\r\n")
            status = int(head.split(b" ", 2)[1])
            length = 0
            for header in head.split(b"\r\n")[1:]:
                key, _, value = header.partition(b":")
                if key.strip().lower() == b"content-length":
                    length = int(value)
            await reader.readexactly(length)
            latencies.append(time.perf_counter() - start)
            counts[0 if 200 <= status < 300 else 1] += 1
    except (OSError, asyncio.IncompleteReadError, ValueError):
        counts[2] += 1
    finally:
        writer.close()


def _raw_load(port: int, request: bytes, connections: int, duration: float, out: object) -> None:
    latencies: list[float] = []
    counts = [0, 0, 0]

    async def main() -> float:
        start = time.perf_counter()
        stop_at = start + duration
        await asyncio.gather(
            *(
                _raw_connection(port, request, stop_at, latencies, counts)
                for _ in range(connections)
            )
        )
        return time.perf_counter() - start

    seconds = asyncio.run(main())
    out.send((seconds, sorted(latencies), counts))  # type: ignore[attr-defined]


def run_raw(
    server: Server, name: str, method: str, path: str, body: str | None, args: argparse.Namespace
) -> Result:
    payload = (body or "").encode()
    request = (
        f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
        f"Authorization: Bearer {server.api_key}\r\nContent-Type: application/json\r\n"
        f"Content-Length: {len(payload)}\r\n\r\n"
    ).encode() + payload
    receive, send = multiprocessing.Pipe(duplex=False)
    process = multiprocessing.Process(
        target=_raw_load, args=(server.port, request, args.connections, args.duration, send)
    )
    process.start()
    if process.pid is None:
        msg = "the load generator process did not start"
        raise RuntimeError(msg)
    pin(args.client_cpu, process.pid)
    seconds, latencies, counts = receive.recv()
    process.join(timeout=30)

    def pct(q: float) -> float:
        return (
            latencies[min(len(latencies) - 1, int(q * len(latencies)))] * 1e3 if latencies else 0.0
        )

    return Result(
        name=name,
        requests=counts[0] + counts[1],
        seconds=seconds,
        errors=counts[2],
        non2xx=counts[1],
        p50=pct(0.50),
        p90=pct(0.90),
        p99=pct(0.99),
        max=latencies[-1] * 1e3 if latencies else 0.0,
    )


def measured(
    runner: Runner,
    server: Server,
    name: str,
    method: str,
    path: str,
    body: str | None,
    args: argparse.Namespace,
) -> Result:
    """Run one load and add the server process's CPU time spent during it."""
    process = psutil.Process(server.process.pid)
    before = process.cpu_times()
    result = runner(server, name, method, path, body, args)
    after = process.cpu_times()
    used = (after.user - before.user) + (after.system - before.system)
    return dataclasses.replace(result, server_cpu_s=used)


def profiled(
    runner: Runner, server: Server, path: str, body: str, args: argparse.Namespace, tmp: Path
) -> str:
    """Load ``act`` once more under py-spy; return the per-layer breakdown as text."""
    out = tmp / "act.pyspy.txt"
    spy = subprocess.Popen(
        [
            *(str(args.py_spy), "record", "--gil", "--rate", "250", "--format", "raw"),
            *("--duration", str(args.duration), "--pid", str(server.process.pid), "-o", str(out)),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    result = runner(server, "act", "POST", path, body, args)
    spy.wait(timeout=args.duration + 60)
    shares: dict[str, int] = {}
    total = 0
    for line in out.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        if not stack:
            continue
        total += int(count)
        leaf = stack.rsplit(";", 1)[-1]
        package = next((p for p in PACKAGES if f"{p}/" in leaf or f"{p}.py" in leaf), "other")
        shares[package] = shares.get(package, 0) + int(count)
    lines = [
        f"py-spy, act under load ({result.rps:.0f} req/s while profiled): share of the "
        f"{total} GIL-holding samples by package of the executing function"
    ]
    for package, n in sorted(shares.items(), key=lambda kv: -kv[1]):
        lines.append(f"  {n / max(total, 1):6.1%}  {package}")
    return "\n".join(lines)


def pin(cpu: int | None, pid: int = 0) -> None:
    if cpu is not None:
        os.sched_setaffinity(pid, {cpu})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=int, default=10, help="seconds per run")
    parser.add_argument("--connections", type=int, default=8, help="keep-alive connections")
    parser.add_argument("--example", default="table1", help="examples/<name>.json and .csv")
    parser.add_argument("--states", type=int, default=1, help="states per act request")
    parser.add_argument(
        "--method", default=None, help="override the example's solve method (e.g. diagonal)"
    )
    parser.add_argument("--py-spy", type=Path, default=None, help="py-spy binary: profile act")
    args = parser.parse_args()
    cpus = sorted(os.sched_getaffinity(0))
    server_cpu = cpus[0] if len(cpus) > 1 else None
    args.client_cpu = cpus[1] if len(cpus) > 1 else None
    use_wrk = shutil.which("wrk") is not None
    runner = run_wrk if use_wrk else run_raw

    with tempfile.TemporaryDirectory(prefix="sigmaq-bench-") as tmp:
        env = {"SIGMAQ_WORKERS": "1"}
        with running_server(
            Path(tmp) / "data", log_path=Path(tmp) / "server.log", env=env
        ) as server:
            if server_cpu is not None:
                for pid in [server.process.pid, *child_pids(server.process.pid)]:
                    os.sched_setaffinity(pid, {server_cpu})
            policy_id, state = prepare_policy(server, args.example, args.method)
            body = {"state": state} if args.states == 1 else {"states": [state] * args.states}
            load_before = os.getloadavg()[0]
            act_path = f"/v1/policies/{policy_id}/act"
            results = [
                measured(runner, server, "healthz", "GET", "/healthz", None, args),
                measured(runner, server, "act", "POST", act_path, json.dumps(body), args),
            ]
            profile = (
                None
                if args.py_spy is None
                else profiled(runner, server, act_path, json.dumps(body), args, Path(tmp))
            )
            load_after = os.getloadavg()[0]

    print(
        f"load generator: {'wrk -t1' if use_wrk else 'asyncio raw HTTP/1.1 (no wrk found)'}, "
        f"{args.connections} connections, {args.duration} s per run; "
        f"server on cpu {server_cpu}, client on cpu {args.client_cpu}; "
        f"example {args.example!r} (method {args.method or 'as in the example'}), "
        f"{args.states} state(s) per act; "
        f"1-min load average {load_before:.1f} before, {load_after:.1f} after "
        f"({len(cpus)} cpus; the machine is shared, so compare with the baseline row)"
    )
    for result in results:
        print(result.line())
    if profile is not None:
        print(profile)
    healthz, act = results
    print(
        f"act vs baseline: {act.rps / healthz.rps:.0%} of /healthz throughput, "
        f"p99 {act.p99 - healthz.p99:+.2f} ms"
    )
    meets = act.rps >= TARGET_RPS and act.p99 <= TARGET_P99_MS and act.errors + act.non2xx == 0
    print(
        f"target: ≥ {TARGET_RPS:.0f} req/s with p99 ≤ {TARGET_P99_MS:.0f} ms and no errors: "
        f"{'MET' if meets else 'MISSED'}"
    )


def child_pids(pid: int) -> list[int]:
    return [child.pid for child in psutil.Process(pid).children(recursive=True)]


if __name__ == "__main__":
    main()
