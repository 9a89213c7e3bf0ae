"""Suite-wide hooks: the run's last lines name the browser tests' screenshots."""

from __future__ import annotations

import time

import pytest

from tests.browser._browser import artifacts_dir

_STARTED = time.time()


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """List the screenshots this run wrote (they are test artifacts for a person to look at)."""
    root = artifacts_dir()
    shots = sorted(p for p in root.glob("*.png") if p.stat().st_mtime >= _STARTED)
    if shots:
        terminalreporter.write_sep("-", "browser screenshots")
        for path in shots:
            terminalreporter.write_line(str(path))
