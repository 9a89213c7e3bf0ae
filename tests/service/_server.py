"""Run ``sigmaq serve`` as a real uvicorn process on a loopback port, for end-to-end tests.

The server runs in its own session (process group), so that stopping it also stops the job
workers it forked, and a crash test can kill the whole group at once the way a container
kill or an OOM-killed host would. Every wait is bounded; :func:`running_server` always
cleans up, whatever the test body raised.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import psutil

REPO_ROOT = Path(__file__).resolve().parents[2]
# An idle machine answers in 2–8 s; 22–30 s were seen with the 2 cores shared at load 13–18.
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 10.0
API_KEY = "e2e-test-key"


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that was free a moment ago.

    The port is released before the server binds it; :func:`start_server` retries on a
    bind failure, which is the only way that race shows.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def serve_command(*, port: int, data_dir: Path) -> list[str]:
    """The command line that starts the service.

    The console script ``sigmaq`` is used when it is installed beside the interpreter (as
    ``make test`` does); otherwise ``python -m service``, the same entry point, so the tests
    also run from a checkout that was never pip-installed.
    """
    args = ["serve", "--host", "127.0.0.1", "--port", str(port), "--data-dir", str(data_dir)]
    script = Path(sys.executable).with_name("sigmaq")
    if script.exists():
        return [str(script), *args]
    return [sys.executable, "-m", "service", *args]


@dataclass
class Server:
    """A started server process.

    Attributes:
        process: The ``sigmaq serve`` process (leader of its own process group).
        port: The loopback port it listens on.
        data_dir: Its data directory (SQLite + artifacts).
        log_path: File that receives its stdout and stderr.
        api_key: The key every request but ``/healthz`` must carry.
    """

    process: subprocess.Popen[bytes]
    port: int
    data_dir: Path
    log_path: Path
    api_key: str = API_KEY
    _stopped: bool = field(default=False, repr=False)

    @property
    def base_url(self) -> str:
        """``http://127.0.0.1:<port>``."""
        return f"http://127.0.0.1:{self.port}"

    def client(self, *, timeout: float = 30.0) -> httpx.Client:
        """An httpx client bound to this server with the API key set."""
        return httpx.Client(
            base_url=self.base_url,
            headers={"Authorization": f"Bearer {self.api_key}"},
            timeout=timeout,
        )

    def log(self) -> str:
        """Everything the server printed so far (for failure messages)."""
        return self.log_path.read_text(errors="replace")

    def kill(self) -> None:
        """SIGKILL the whole process group at once (server and job workers), then reap it."""
        self._signal_group(signal.SIGKILL)
        self.process.wait(timeout=STOP_TIMEOUT_S)
        self._wait_group_gone()
        self._stopped = True

    def stop(self) -> None:
        """SIGTERM the server; SIGKILL the group if it has not exited within the bound."""
        if self._stopped:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGKILL)
                self.process.wait(timeout=STOP_TIMEOUT_S)
        # Job workers orphaned by a server that exited without reaping them.
        self._signal_group(signal.SIGKILL)
        self._wait_group_gone()
        self._stopped = True

    def _signal_group(self, sig: signal.Signals) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, sig)

    def _wait_group_gone(self) -> None:
        deadline = time.monotonic() + STOP_TIMEOUT_S
        while time.monotonic() < deadline:
            if not group_members(self.process.pid):
                return
            time.sleep(0.02)
        msg = f"process group {self.process.pid} still alive {STOP_TIMEOUT_S} s after SIGKILL"
        raise RuntimeError(msg)


def group_members(pgid: int) -> list[int]:
    """PIDs of the live (not zombie) processes in process group ``pgid``.

    Zombies are left out on purpose: orphaned workers are re-parented to the machine's init,
    which may reap them late, and a zombie holds no port, file or lock.
    """
    members = []
    for proc in psutil.process_iter(["pid", "status"]):
        try:
            if os.getpgid(proc.info["pid"]) == pgid and proc.info["status"] != "zombie":
                members.append(proc.info["pid"])
        except ProcessLookupError:
            continue
    return members


def start_server(
    data_dir: Path,
    *,
    log_path: Path,
    env: Mapping[str, str] | None = None,
    attempts: int = 3,
    start_timeout: float = START_TIMEOUT_S,
) -> Server:
    """Start ``sigmaq serve`` on a free loopback port and wait until ``/healthz`` answers 200.

    Args:
        data_dir: Data directory for the server (created if missing); reuse one to restart.
        log_path: File the server's stdout/stderr are appended to.
        env: Extra ``SIGMAQ_`` settings for the process.
        attempts: Ports to try, in case another process took the free port first.
        start_timeout: Seconds each attempt may take to answer ``/healthz``.

    Returns:
        The running server.

    Raises:
        RuntimeError: The server exited or did not become healthy within the bound.
    """
    data_dir.mkdir(parents=True, exist_ok=True)
    child_env = {
        **os.environ,
        "PYTHONPATH": str(REPO_ROOT),
        "SIGMAQ_API_KEYS": API_KEY,
        **(env or {}),
    }
    failures: list[str] = []
    for _ in range(attempts):
        port = free_port()
        with log_path.open("ab") as log:
            process = subprocess.Popen(
                serve_command(port=port, data_dir=data_dir),
                cwd=REPO_ROOT,
                env=child_env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        server = Server(process=process, port=port, data_dir=data_dir, log_path=log_path)
        try:
            _wait_healthy(server, start_timeout)
        except RuntimeError as err:
            server.stop()
            failures.append(str(err))
            continue
        return server
    msg = f"sigmaq serve did not start in {attempts} attempts: {failures!r}\n{_tail(log_path)}"
    raise RuntimeError(msg)


def _wait_healthy(server: Server, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        code = server.process.poll()
        if code is not None:
            msg = f"server exited with code {code} before /healthz answered"
            raise RuntimeError(msg)
        try:
            response = httpx.get(f"{server.base_url}/healthz", timeout=1.0)
        except httpx.TransportError:
            time.sleep(0.05)
            continue
        if response.status_code == 200:
            return
        time.sleep(0.05)
    msg = f"/healthz did not answer 200 within {timeout} s"
    raise RuntimeError(msg)


def _tail(path: Path, lines: int = 40) -> str:
    text = path.read_text(errors="replace") if path.exists() else ""
    return "\n".join(text.splitlines()[-lines:])


@contextlib.contextmanager
def running_server(
    data_dir: Path, *, log_path: Path, env: Mapping[str, str] | None = None
) -> Iterator[Server]:
    """Context manager around :func:`start_server` that always stops the server."""
    server = start_server(data_dir, log_path=log_path, env=env)
    try:
        yield server
    finally:
        server.stop()
