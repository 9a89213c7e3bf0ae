"""Peak memory (RSS) of the server while it receives and ingests a 1 GB CSV upload.

One ``sigmaq serve`` process on a loopback port. The client streams a multipart body built
from a generator (the CSV is never held in memory or written to disk on the client side):
first a small baseline upload, then the large one. A sampler thread reads the RSS of the
server process and of its job workers (psutil, every ``--interval`` seconds) while each upload
is in flight and, if the upload started an ingest job, until that job ends. Target: peak
≤ 500 MB. Run from the repository root:

    .venv/bin/python bench/upload_rss.py [--size-mb 1000] [--baseline-mb 1]

The CSV is a time series without an episode column: blocks of ``BLOCK_ROWS`` random rows,
each block ending with ``truncated=1``, so that repeating one block's bytes yields valid,
separate episodes at generator speed.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import psutil

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from tests.service._server import Server, running_server  # noqa: E402

TARGET_MB = 500.0
MB = 1_000_000
BLOCK_ROWS = 5_000
LOG_SPEC = {
    "format": "csv",
    "layout": "timeseries",
    "state": ["pressure", "level"],
    "action": "valve",
    "reward": "reward",
    "truncated": "truncated",
}


def csv_block(seed: int = 0) -> bytes:
    """One episode of ``BLOCK_ROWS`` rows (no header), about 40 bytes a row."""
    rng = np.random.default_rng(seed)
    pressure = rng.uniform(80.0, 140.0, BLOCK_ROWS)
    level = rng.uniform(-1.0, 1.0, BLOCK_ROWS)
    valve = rng.integers(0, 3, BLOCK_ROWS)
    reward = rng.normal(0.0, 1.0, BLOCK_ROWS)
    truncated = np.zeros(BLOCK_ROWS, dtype=int)
    truncated[-1] = 1
    rows = (
        f"{p:.4f},{lv:.5f},{a},{r:.5f},{t}\n"
        for p, lv, a, r, t in zip(pressure, level, valve, reward, truncated, strict=True)
    )
    return "".join(rows).encode()


def csv_stream(size: int) -> Iterator[bytes]:
    """Yield a CSV of at least ``size`` bytes: the header, then whole blocks."""
    yield b"pressure,level,valve,reward,truncated\n"
    block = csv_block()
    for _ in range(max(1, -(-size // len(block)))):
        yield block


def multipart_stream(boundary: str, size: int, sent: list[int]) -> Iterator[bytes]:
    """The multipart/form-data body: ``spec`` (JSON), then ``file`` (the CSV), streamed."""
    head = (
        f"--{boundary}\r\n"
        'Content-Disposition: form-data; name="spec"\r\n'
        "Content-Type: application/json\r\n\r\n"
        f"{json.dumps(LOG_SPEC)}\r\n"
        f"--{boundary}\r\n"
        'Content-Disposition: form-data; name="file"; filename="big.csv"\r\n'
        "Content-Type: text/csv\r\n\r\n"
    ).encode()
    yield head
    for chunk in csv_stream(size):
        sent[0] += len(chunk)
        yield chunk
    yield f"\r\n--{boundary}--\r\n".encode()


class RssSampler:
    """Samples the RSS of a process and its children in a background thread (bytes)."""

    def __init__(self, pid: int, interval: float) -> None:
        self._root = psutil.Process(pid)
        self._interval = interval
        self._stop = threading.Event()
        self.peak_server = 0
        self.peak_worker = 0
        self.peak_total = 0
        self.peak_pss = 0
        self.samples = 0
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                server = self._root.memory_info().rss
                tree = [self._root, *self._root.children(recursive=True)]
                children = [_rss(child) for child in tree[1:]]
                pss = sum(_pss(process) for process in tree)
            except psutil.NoSuchProcess:
                return
            self.peak_pss = max(self.peak_pss, pss)
            self.peak_server = max(self.peak_server, server)
            self.peak_worker = max(self.peak_worker, *children, 0)
            self.peak_total = max(self.peak_total, server + sum(children))
            self.samples += 1
            self._stop.wait(self._interval)


def vm_hwm(pid: int) -> int:
    """The kernel's record of a process's peak RSS since it started (VmHWM), in bytes."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except FileNotFoundError:
        return 0
    return 0


def _pss(process: psutil.Process) -> int:
    """Proportional set size: shared pages split between the processes that map them."""
    try:
        return int(process.memory_full_info().pss)
    except psutil.NoSuchProcess:
        return 0


def _rss(process: psutil.Process) -> int:
    try:
        return int(process.memory_info().rss)
    except psutil.NoSuchProcess:
        return 0


@dataclass(frozen=True)
class Measured:
    """Figures of one upload."""

    name: str
    body_mb: float
    upload_s: float
    ingest_s: float
    status: str
    peak_server_mb: float
    peak_worker_mb: float
    peak_total_mb: float
    peak_pss_mb: float
    hwm_server_mb: float
    hwm_worker_mb: float
    samples: int

    def line(self) -> str:
        return (
            f"{self.name:<9} {self.body_mb:8.1f} MB  upload {self.upload_s:6.1f} s "
            f"({self.body_mb / max(self.upload_s, 1e-9):6.1f} MB/s)  ingest {self.ingest_s:6.1f} s "
            f"[{self.status}]  peak RSS: server {self.peak_server_mb:6.1f} MB, one job worker "
            f"{self.peak_worker_mb:6.1f} MB, sum of the tree {self.peak_total_mb:6.1f} MB "
            f"(PSS {self.peak_pss_mb:6.1f} MB) ({self.samples} samples); kernel VmHWM "
            f"since start: server {self.hwm_server_mb:6.1f} MB, largest worker "
            f"{self.hwm_worker_mb:6.1f} MB"
        )


def upload(server: Server, name: str, size: int, interval: float) -> Measured:
    """Stream one upload of about ``size`` CSV bytes and wait for its ingest to end."""
    boundary = f"sigmaq-{secrets.token_hex(8)}"
    sent = [0]
    with server.client(timeout=600.0) as client, RssSampler(server.process.pid, interval) as rss:
        start = time.perf_counter()
        response = client.post(
            "/v1/datasets",
            content=multipart_stream(boundary, size, sent),
            headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
        )
        uploaded = time.perf_counter()
        if response.status_code >= 400:
            msg = f"{name} upload answered {response.status_code}: {response.text[:500]}"
            raise RuntimeError(msg)
        body = response.json()
        status = str(body.get("status", "ready"))
        job_id = body.get("job_id")
        while job_id is not None:
            job = client.get(f"/v1/jobs/{job_id}").json()
            status = job["status"]
            if status in ("succeeded", "failed", "cancelled"):
                break
            time.sleep(0.2)
        ended = time.perf_counter()
    workers = psutil.Process(server.process.pid).children(recursive=True)
    return Measured(
        hwm_server_mb=vm_hwm(server.process.pid) / MB,
        hwm_worker_mb=max((vm_hwm(w.pid) for w in workers), default=0) / MB,
        name=name,
        body_mb=sent[0] / MB,
        upload_s=uploaded - start,
        ingest_s=ended - uploaded,
        status=status,
        peak_server_mb=rss.peak_server / MB,
        peak_worker_mb=rss.peak_worker / MB,
        peak_total_mb=rss.peak_total / MB,
        peak_pss_mb=rss.peak_pss / MB,
        samples=rss.samples,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size-mb", type=float, default=1000.0, help="large upload, in MB")
    parser.add_argument("--baseline-mb", type=float, default=1.0, help="small upload, in MB")
    parser.add_argument("--interval", type=float, default=0.05, help="RSS sampling period, s")
    args = parser.parse_args()
    size = int(args.size_mb * MB)

    with tempfile.TemporaryDirectory(prefix="sigmaq-bench-") as tmp:
        env = {"SIGMAQ_WORKERS": "1", "SIGMAQ_MAX_UPLOAD_BYTES": str(size + 100 * MB)}
        with running_server(
            Path(tmp) / "data", log_path=Path(tmp) / "server.log", env=env
        ) as server:
            idle_mb = psutil.Process(server.process.pid).memory_info().rss / MB
            results = [
                upload(server, "baseline", int(args.baseline_mb * MB), args.interval),
                upload(server, "large", size, args.interval),
            ]
            workers = psutil.Process(server.process.pid).children(recursive=True)
            worker_after_mb = max((_rss(w) for w in workers), default=0) / MB

    print(f"server idle RSS {idle_mb:.1f} MB (after start-up, before any upload)")
    for result in results:
        print(result.line())
    print(
        f"job worker RSS after the ingest: {worker_after_mb:.1f} MB (idle in the pool); "
        "the RSS sum counts shared library pages once per process (an upper bound); PSS "
        "splits them"
    )
    large = results[1]
    ok = large.status in ("succeeded", "ready")
    for what, value in (
        ("server process", large.peak_server_mb),
        ("server + job workers (RSS sum)", large.peak_total_mb),
        ("server + job workers (PSS sum)", large.peak_pss_mb),
    ):
        verdict = "MET" if value <= TARGET_MB and ok else "MISSED"
        print(
            f"target: peak RSS of the {what} ≤ {TARGET_MB:.0f} MB during a "
            f"{large.body_mb:.0f} MB upload and its ingest: {verdict} ({value:.1f} MB; "
            f"small-upload baseline {results[0].peak_server_mb:.1f} MB server, "
            f"{results[0].peak_total_mb:.1f} MB tree)"
        )


if __name__ == "__main__":
    main()
