"""The HTML report and the API docs in a real browser, with the network cut off.

Every page is opened in headless Chromium with all requests outside its own origin aborted
and recorded: the tests assert that none was even attempted, that nothing was logged as an
error, that every plot drew, and that the headline and the warnings are on the page. Each
test saves a full-page screenshot (see tests/browser/_browser.py for where).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from core.report import Report
from service.cli import main
from tests.browser._browser import Watched, browser, screenshot, watch
from tests.service._server import REPO_ROOT, Server, running_server
from tests.service.test_e2e import solve

__all__ = ["browser"]  # the fixture, imported for the tests below

EXAMPLES = REPO_ROOT / "examples"
LOAD_TIMEOUT_MS = 20_000


def _plots(page: Any) -> list[dict[str, float]]:
    """Per inline plot: its drawn size and how many shapes it holds."""
    result: list[dict[str, float]] = page.eval_on_selector_all(
        ".plot > svg",
        """svgs => svgs.map(s => {
            const box = s.getBoundingClientRect();
            return {width: box.width, height: box.height,
                    shapes: s.querySelectorAll('path, rect, use, image').length};
        })""",
    )
    return result


def _expected_headlines(report: Report) -> list[str]:
    """The headline of each solution, worked out from the report's own figures."""
    lines = []
    for s in report.solutions:
        gain = s.summary.solved.guaranteed - s.summary.behaviour.expected
        if s.xi < 0:
            what = "optimistic (ξ < 0), no guarantee"
        elif s.xi == 0:
            what = f"{'better' if gain > 0 else 'not better'} than today's operation in expectation"
            what += " (ξ = 0, no margin)"
        elif gain > 0:
            what = "guaranteed better than today's operation"
        else:
            what = "not guaranteed better than today's operation"
        lines.append(f"ξ = {s.xi:.4g} (Φ = {s.confidence:.3g}): {what}")
    return lines


def _check_report_page(watched: Watched, report: Report, origin: str, name: str) -> None:
    page = watched.page
    page.wait_for_load_state("load")
    shot = screenshot(page, name)
    assert shot.stat().st_size > 10_000
    assert watched.errors == []
    assert watched.blocked == []
    assert watched.requests
    assert all(url.startswith(origin) for url in watched.requests)
    plots = _plots(page)
    expected = 2 + len(report.solutions) + 1 + (report.model_check.predicted is not None)
    assert len(plots) == expected
    for plot in plots:
        assert plot["width"] > 200, plot
        assert plot["height"] > 50, plot
        assert plot["shapes"] >= 5, plot
    headlines = [" ".join(t.split()) for t in page.locator("#verdict .word").all_inner_texts()]
    assert headlines == _expected_headlines(report)
    codes = page.locator("#warnings tr.warning td.code").all_inner_texts()
    assert codes == [w.code for w in report.warnings] + [
        w.code for s in report.solutions for w in s.warnings
    ]
    assert codes


def test_the_page_written_by_the_cli_renders_offline(browser: Any, tmp_path: Path) -> None:
    spec = json.loads((EXAMPLES / "boiler.json").read_text())
    spec["solve"]["method"] = "diagonal"  # seconds, not the full covariance's tens of seconds
    (tmp_path / "boiler.json").write_text(json.dumps(spec))
    out, html = tmp_path / "boiler-report.json", tmp_path / "boiler-report.html"
    code = main(
        ["solve", str(EXAMPLES / "boiler.csv"), "--spec", str(tmp_path / "boiler.json"),
         "--holdout", "0.4", "--out", str(out), "--html", str(html), "--quiet"]
    )  # fmt: skip
    assert code == 0
    report = Report.model_validate_json(out.read_text())
    url = html.resolve().as_uri()
    watched = watch(browser, url)
    watched.page.goto(url, timeout=LOAD_TIMEOUT_MS)
    _check_report_page(watched, report, url, "report-cli-boiler")
    assert "Passed." in watched.page.locator("#model-check").inner_text()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    root = tmp_path_factory.mktemp("browser")
    # No API keys: the interactive docs exist only then (a browser page cannot send a key).
    env = {"SIGMAQ_WORKERS": "1", "SIGMAQ_API_KEYS": ""}
    with running_server(root / "data", log_path=root / "server.log", env=env) as srv:
        yield srv


def test_the_page_served_by_the_api_renders_offline(browser: Any, server: Server) -> None:
    with server.client() as client:
        _, _, job, policy_id = solve(client, "table1", xi=[1.0, 0.0, -1.0])
        assert job["status"] == "succeeded", job
        report = Report.model_validate_json(client.get(f"/v1/policies/{policy_id}").content)
    watched = watch(browser, server.base_url)
    response = watched.page.goto(
        f"{server.base_url}/v1/policies/{policy_id}/report.html", timeout=LOAD_TIMEOUT_MS
    )
    assert response is not None
    assert response.status == 200
    _check_report_page(watched, report, server.base_url, "report-api-table1")


def test_the_swagger_page_shows_every_operation_with_the_network_cut_off(
    browser: Any, server: Server
) -> None:
    document = httpx.get(f"{server.base_url}/openapi.json").json()
    operations = sum(len(item) for item in document["paths"].values())
    watched = watch(browser, server.base_url)
    page = watched.page
    page.goto(f"{server.base_url}/docs", timeout=LOAD_TIMEOUT_MS)
    page.wait_for_selector(".opblock", timeout=LOAD_TIMEOUT_MS)
    assert page.locator(".opblock").count() == operations
    assert page.locator(".opblock-summary-path", has_text="/report.html").count() == 1
    screenshot(page, "docs-swagger", full_page=False)
    assert watched.blocked == []
    assert watched.errors == []


def test_the_redoc_page_shows_the_operations_with_the_network_cut_off(
    browser: Any, server: Server
) -> None:
    watched = watch(browser, server.base_url)
    page = watched.page
    page.goto(f"{server.base_url}/redoc", timeout=LOAD_TIMEOUT_MS)
    document = httpx.get(f"{server.base_url}/openapi.json").json()
    summaries = {op["summary"] for item in document["paths"].values() for op in item.values()}
    page.wait_for_selector("h2:text-is('Get Policy Report Html')", state="attached")
    headings = set(page.locator("h2").all_inner_texts())
    assert summaries <= headings, summaries - headings
    screenshot(page, "docs-redoc", full_page=False)
    assert watched.blocked == []
    assert watched.errors == []
