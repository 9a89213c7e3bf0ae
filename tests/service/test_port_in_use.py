"""``sigmaq serve`` on a port in use exits 3 with a message that says how to pick another."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.cli import main
from service.ports import PortInUse, check_port_free


@pytest.fixture
def taken_port() -> Iterator[int]:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield int(sock.getsockname()[1])


def test_serve_on_a_port_in_use_exits_3_before_opening_the_store(
    taken_port: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data_dir = tmp_path / "data"
    code = main(["serve", "--port", str(taken_port), "--data-dir", str(data_dir)])
    assert code == 3
    assert capsys.readouterr().err == (
        f"sigmaq: error: port {taken_port} is in use; pass --port N or set SIGMAQ_PORT\n"
    )
    assert [p.name for p in data_dir.iterdir()] == [".lock"]  # no database, no artifacts


def test_the_environment_port_is_checked_too(
    taken_port: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SIGMAQ_PORT", str(taken_port))
    assert main(["serve", "--data-dir", str(tmp_path)]) == 3


def test_a_free_port_passes_and_port_0_is_never_in_use(taken_port: int) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        free = int(probe.getsockname()[1])
    check_port_free("127.0.0.1", free)
    check_port_free("127.0.0.1", 0)
    with pytest.raises(PortInUse, match=f"port {taken_port} is in use"):
        check_port_free("localhost", taken_port)
