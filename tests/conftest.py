"""Suite-wide hooks and fixtures: browser screenshots at the end, a throwaway PostgreSQL."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from tests.browser._browser import artifacts_dir
from tests.postgres import new_database, throwaway_postgres

_STARTED = time.time()


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """List the screenshots this run wrote (they are test artifacts for a person to look at)."""
    root = artifacts_dir()
    shots = sorted(p for p in root.glob("*.png") if p.stat().st_mtime >= _STARTED)
    if shots:
        terminalreporter.write_sep("-", "browser screenshots")
        for path in shots:
            terminalreporter.write_line(str(path))


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[str]:
    """A PostgreSQL server for this test session (its URL), started on first use."""
    with throwaway_postgres() as url:
        yield url


@pytest.fixture
def postgres_url(postgres_server: str) -> str:
    """The URL of an empty PostgreSQL database of this test's own."""
    return new_database(postgres_server)
