"""Headless Chromium (Debian's ``chromium`` package) driven by Playwright, for the page tests.

Playwright cannot download its own browsers here, so it launches ``/usr/bin/chromium``.
Without that browser the tests skip with the reason, except under CI (``CI=true``), where
they fail: CI installs it (.ci/run), so its absence there is a broken setup, not a choice.

Screenshots go to ``$SIGMAQ_TEST_ARTIFACTS`` (default ``<tmp>/sigmaq-test-artifacts``); the
run's last lines list the ones it wrote (tests/conftest.py).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS_ENV = "SIGMAQ_TEST_ARTIFACTS"


def artifacts_dir() -> Path:
    """Where the screenshots go (created on demand)."""
    default = Path(tempfile.gettempdir()) / "sigmaq-test-artifacts"
    path = Path(os.environ.get(ARTIFACTS_ENV) or default)
    path.mkdir(parents=True, exist_ok=True)
    return path


def require_chromium() -> None:
    """Skip (fail under CI) unless Playwright and Debian's chromium are both installed."""
    problems = []
    if not CHROMIUM.exists():
        problems.append(f"{CHROMIUM} is missing (apt-get install chromium)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        problems.append("playwright is not installed (pip install -e '.[test]')")
    if not problems:
        return
    reason = "browser tests need a browser: " + "; ".join(problems)
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(reason)
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """A headless Chromium for the module's tests."""
    require_chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=str(CHROMIUM))
        try:
            yield launched
        finally:
            launched.close()


@dataclass
class Watched:
    """A page with everything it logged and requested.

    Attributes:
        page: The Playwright page.
        errors: Console errors and uncaught exceptions, as text.
        requests: URL of every request the page made (data: URLs make none).
        blocked: Requests that left ``origin`` and were refused.
    """

    page: Any
    errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    blocked: list[str] = field(default_factory=list)


def watch(browser: Any, origin: str, **context_options: Any) -> Watched:
    """A new page that may load from ``origin`` only; any other request is aborted and recorded.

    Args:
        browser: The launched browser.
        origin: The one URL prefix allowed (``http://127.0.0.1:port`` or a file URL).
        context_options: Passed to ``browser.new_context`` (headers, viewport, ...).
    """
    context = browser.new_context(viewport={"width": 1100, "height": 900}, **context_options)
    page = context.new_page()
    watched = Watched(page=page)

    def route(request_route: Any) -> None:
        url = request_route.request.url
        if url.startswith(origin):
            request_route.continue_()
        else:
            watched.blocked.append(url)
            request_route.abort()

    # Interception cuts the network (http and https) off; the request event sees file URLs too.
    context.route("**/*", route)
    page.on("request", lambda request: watched.requests.append(request.url))
    page.on(
        "console",
        lambda message: watched.errors.append(message.text) if message.type == "error" else None,
    )
    page.on("pageerror", lambda error: watched.errors.append(str(error)))
    return watched


def screenshot(page: Any, name: str, *, full_page: bool = True) -> Path:
    """A PNG of ``page`` (the whole page, or the viewport) in the artifacts directory."""
    path = artifacts_dir() / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page)
    return path
