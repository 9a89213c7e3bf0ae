"""Without a browser the page tests skip with the reason, but under CI they fail."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.browser import _browser


@pytest.fixture
def no_chromium(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(_browser, "CHROMIUM", tmp_path / "no-chromium")


REASON = "browser tests need a browser: {path} is missing (apt-get install chromium)"


@pytest.mark.usefixtures("no_chromium")
def test_a_missing_chromium_skips_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception) as caught:
        _browser.require_chromium()
    assert str(caught.value) == REASON.format(path=_browser.CHROMIUM)


@pytest.mark.usefixtures("no_chromium")
def test_a_missing_chromium_fails_under_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception) as caught:
        _browser.require_chromium()
    assert str(caught.value) == REASON.format(path=_browser.CHROMIUM)
