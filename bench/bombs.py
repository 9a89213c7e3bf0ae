"""Decompression bombs against a real server: time to refusal and the server's peak RSS.

One ``sigmaq serve`` process on a loopback port (default settings: 64 MiB record cap, uploads
up to 8 MiB parsed in the request). The bombs of issue 12, item 5, built in memory by
``tests/broken_files.py``: an MCAP file whose zstd chunk declares 1,000 bytes and inflates to
2 GiB (the frame carries its true content size), the same declaring 60 MiB (under the cap, so
the reader inflates up to the cap before refusing), and an lz4 chunk of 1.5 GiB of zeros.
Each is sent alone, then two and four at once; last, an lz4 bomb of 3 GiB (13 MB on disk,
over the inline size) goes through an ingest job, twice (the first job starts the pool's
worker process). A sampler thread reads the RSS of the server process and its job workers
(psutil, every 20 ms). Targets: 422 within 5 s, server peak ≤ 500 MB.
Run from the repository root:

    .venv/bin/python bench/bombs.py
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from tests.broken_files import MCAP_SPEC, lz4_bomb, zstd_bomb  # noqa: E402
from tests.service._server import running_server  # noqa: E402

GIB = 1 << 30
MIB = 1 << 20
MB = 1_000_000


class Sampler(threading.Thread):
    """Peak RSS of a process and its children, sampled until stopped."""

    def __init__(self, pid: int, interval: float = 0.02) -> None:
        super().__init__(daemon=True)
        self._process = psutil.Process(pid)
        self._interval = interval
        self._stop_event = threading.Event()
        self.peak_server = 0
        self.peak_tree = 0

    def run(self) -> None:
        while not self._stop_event.is_set():
            try:
                server = self._process.memory_info().rss
                tree = server + sum(
                    c.memory_info().rss for c in self._process.children(recursive=True)
                )
            except psutil.Error:
                break
            self.peak_server = max(self.peak_server, server)
            self.peak_tree = max(self.peak_tree, tree)
            time.sleep(self._interval)

    def stop(self) -> None:
        self._stop_event.set()
        self.join()


def post(client, name: str, content: bytes, out: list[tuple[int, float, str]]) -> None:
    start = time.perf_counter()
    response = client.post(
        "/v1/datasets",
        files={"file": (name, content, "application/octet-stream")},
        data={"spec": json.dumps(MCAP_SPEC)},
    )
    detail = response.json().get("detail", "")
    out.append((response.status_code, time.perf_counter() - start, detail))


def job_bomb(client, pid: int, when: str) -> None:
    """An lz4 bomb over the inline size (8 MiB on disk): parsed as an ingest job."""
    content = lz4_bomb(total=3 * GIB)
    sampler = Sampler(pid)
    sampler.start()
    start = time.perf_counter()
    response = client.post(
        "/v1/datasets",
        files={"file": ("bomb.mcap", content, "application/octet-stream")},
        data={"spec": json.dumps(MCAP_SPEC)},
    )
    job = response.json()
    while job.get("status") not in ("failed", "succeeded", "cancelled"):
        time.sleep(0.05)
        job = client.get(f"/v1/jobs/{response.json()['job_id']}").json()
    elapsed = time.perf_counter() - start
    sampler.stop()
    worker = sampler.peak_tree - sampler.peak_server
    print(
        f"job ({when}): lz4 3 GiB, declares 1000 B, {len(content) / MB:.1f} MB on disk: "
        f"{response.status_code} then job {job['status']} "
        f"({job['error']['status'] if job.get('error') else '-'}) after {elapsed:.2f} s; "
        f"server peak {sampler.peak_server / MB:.0f} MB, tree peak {sampler.peak_tree / MB:.0f} MB "
        f"(workers ≈ {worker / MB:.0f} MB)"
    )


def main() -> int:
    print(f"# bombs: load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    start = time.perf_counter()
    bombs = {
        "zstd 2 GiB, declares 1000 B": zstd_bomb(total=2 * GIB),
        "zstd 2 GiB, declares 60 MiB": zstd_bomb(total=2 * GIB, declared=60 * MIB),
        "lz4 1.5 GiB, declares 1000 B": lz4_bomb(total=3 * GIB // 2),
    }
    print(f"# built in {time.perf_counter() - start:.1f} s")
    with (
        tempfile.TemporaryDirectory() as tmp,
        running_server(Path(tmp) / "data", log_path=Path(tmp) / "server.log") as server,
        server.client(timeout=120.0) as client,
    ):
        baseline = psutil.Process(server.process.pid).memory_info().rss
        print(f"server RSS before: {baseline / MB:.0f} MB")
        print("| bomb | on disk | sent | status | time to refusal | server peak RSS |")
        print("|---|---|---|---|---|---|")
        for label, content in bombs.items():
            for copies in (1, 2, 4):
                sampler = Sampler(server.process.pid)
                sampler.start()
                results: list[tuple[int, float, str]] = []
                threads = [
                    threading.Thread(target=post, args=(client, "bomb.mcap", content, results))
                    for _ in range(copies)
                ]
                for thread in threads:
                    thread.start()
                for thread in threads:
                    thread.join()
                sampler.stop()
                statuses = "/".join(str(r[0]) for r in results)
                slowest = max(r[1] for r in results)
                print(
                    f"| {label} | {len(content) / 1000:.0f} KB | {copies} at once | "
                    f"{statuses} | {slowest:.2f} s | {sampler.peak_server / MB:.0f} MB "
                    f"(tree {sampler.peak_tree / MB:.0f} MB) |"
                )
        print(f"message: {results[0][2]}")
        for when in ("cold worker", "warm worker"):
            job_bomb(client, server.process.pid, when)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
