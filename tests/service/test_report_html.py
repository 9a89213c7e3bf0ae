"""The HTML review page: self-contained, every section present, figures as the report says."""

from __future__ import annotations

import json
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from core.pipeline import run
from core.report import CollectMore, Report, Solution
from core.spec import load_spec, parse_spec
from core.warning_codes import WARNING_CODES, warning_detail
from service.cli import main
from service.report_html import render_report
from service.report_html._improvement import improvement_of
from service.report_html._maps import MapAxes, cell_arrays, frontier, map_axes, project
from tests.service.conftest import ESTIMATOR, GAMMA, GRID, chain_log, problem, upload, wait_job

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def boiler_spec() -> Any:
    """The boiler example with the diagonal solver (seconds instead of the full solve)."""
    data = load_spec(EXAMPLES / "boiler.json").model_dump(mode="json")
    data["solve"]["method"] = "diagonal"
    return parse_spec(data, source="boiler.json, diagonal")


@pytest.fixture(scope="module")
def boiler() -> Report:
    # 40 % of the 8 runs held out: enough complete episodes for the model check to run.
    return run(EXAMPLES / "boiler.csv", boiler_spec(), holdout=0.4)


@pytest.fixture(scope="module")
def boiler_html(boiler: Report) -> str:
    return render_report(boiler, source="boiler.json")


@pytest.fixture(scope="module")
def table1() -> Report:
    data = load_spec(EXAMPLES / "table1.json").model_dump(mode="json")
    data["solve"]["xi"] = [1.0, 0.0, -1.0]
    return run(EXAMPLES / "table1.csv", parse_spec(data, source="table1.json"))


class _Page(HTMLParser):
    """Tags, attributes, text and inline SVG elements of a page."""

    def __init__(self, html: str) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.text: list[str] = []
        self.svgs: list[dict[str, int]] = []
        self._svg_depth = 0
        self.feed(html)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.tags.append((tag, dict(attrs)))
        if tag == "svg":
            if self._svg_depth == 0:
                self.svgs.append({})
            self._svg_depth += 1
        elif self._svg_depth:
            counts = self.svgs[-1]
            counts[tag] = counts.get(tag, 0) + 1

    def handle_startendtag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.handle_starttag(tag, attrs)
        if tag == "svg":
            self._svg_depth -= 1

    def handle_endtag(self, tag: str) -> None:
        if tag == "svg":
            self._svg_depth -= 1

    def handle_data(self, data: str) -> None:
        self.text.append(data)

    @property
    def words(self) -> str:
        return re.sub(r"\s+", " ", " ".join(self.text))


def test_the_page_references_nothing_outside_itself(boiler_html: str) -> None:
    html = boiler_html
    page = _Page(html)
    tags = {t for t, _ in page.tags}
    assert not tags & {"script", "link", "iframe", "img", "object", "embed", "base"}
    for tag, attrs in page.tags:
        for name in ("src", "href", "xlink:href", "action", "srcset"):
            value = attrs.get(name)
            if value is not None:
                assert value.startswith(("#", "data:image/png;base64,")), (tag, name, value)
    assert "@import" not in html
    assert re.findall(r"url\((?!#)", html) == []
    assert "default-src 'none'" in html  # the browser itself refuses any load


def test_every_plot_is_an_inline_svg_with_drawn_paths(
    boiler: Report, boiler_html: str, table1: Report
) -> None:
    assert boiler.model_check.predicted is not None
    assert table1.model_check.predicted is None
    # Curve, one departure map per ξ, coverage map, actions, the model check if it ran.
    for html, plots in ((boiler_html, 5), (render_report(table1), 6)):
        page = _Page(html)
        assert len(page.svgs) == plots
        for svg in page.svgs:
            assert svg.get("path", 0) >= 5, svg


def test_the_improvement_block_becomes_the_verdict(table1: Report) -> None:
    # Changed in issue 11: every solution has the block, so the page always reads it.
    page = _Page(render_report(table1))
    words = page.words
    for s in table1.solutions:
        imp = s.improvement
        word = {
            "deploy": "Deploy",
            "not-better": "Not better than today's operation",
            "collect-more-data": "Collect more data",
        }[imp.verdict]
        assert f"ξ = {s.xi:.4g} (Φ = {s.confidence:.3g}): {word}" in words
        assert re.sub(r"\s+", " ", imp.verdict_reason) in words
        assert f"expected E[ΔV] {imp.expected:+.4g}" in words
        assert f"E[ΔV] − ξσ(ΔV) {imp.guaranteed:+.4g}" in words
        assert f"Held-out check: {imp.validated}." in words
    verdicts = [a["data-verdict"] for t, a in page.tags if "data-verdict" in a]
    assert verdicts == [s.improvement.verdict for s in table1.solutions]


def test_collect_more_lists_the_pairs_with_their_share(table1: Report) -> None:
    first = table1.solutions[0]
    block = first.improvement.model_copy(
        update={
            "verdict": "collect-more-data",
            "collect_more": [CollectMore(cell=1, index=[1], action=0, share=0.125)],
        }
    )
    solution = first.model_copy(update={"improvement": block})
    report = table1.model_copy(update={"solutions": [solution, *table1.solutions[1:]]})
    words = _Page(render_report(report)).words
    assert "Where more data would help most" in words
    assert "1 0 0.125" in words


@pytest.mark.parametrize(
    "holder",
    [
        pytest.param(lambda b: type("S", (), {"improvement": b})(), id="attribute"),
        pytest.param(lambda b: type("S", (), {"model_extra": {"improvement": b}})(), id="extra"),
        pytest.param(lambda b: {"improvement": b}, id="mapping"),
    ],
)
def test_the_improvement_block_is_read_from_an_attribute_extras_or_a_mapping(holder: Any) -> None:
    block = {"verdict": "deploy", "collect_more": []}
    assert improvement_of(holder(block)) == block


def test_a_reports_solution_gives_its_block(table1: Report) -> None:
    block = improvement_of(table1.solutions[0])
    assert block == table1.solutions[0].improvement.model_dump(mode="json")


def test_every_warning_appears_with_its_remedy(boiler: Report, boiler_html: str) -> None:
    page = _Page(boiler_html)
    words = page.words
    shown = [a["data-code"] for t, a in page.tags if t == "tr" and "data-code" in a]
    listed = [w.code for w in boiler.warnings] + [
        w.code for s in boiler.solutions for w in s.warnings
    ]
    assert shown == listed
    assert {"unvisited", "clipped"} <= set(shown)
    for w in [*boiler.warnings, *(w for s in boiler.solutions for w in s.warnings)]:
        assert re.sub(r"\s+", " ", warning_detail(w.message)) in words
        assert WARNING_CODES[w.code].remedy in words


def test_the_record_holds_the_spec_the_data_summary_and_the_version(
    boiler: Report, boiler_html: str
) -> None:
    html = boiler_html
    words = _Page(html).words
    spec = json.dumps(boiler.spec.model_dump(mode="json"), indent=2, ensure_ascii=False)
    assert spec.replace('"', "&#34;") in html
    assert f"rows read {boiler.coverage.rows}" in words
    assert f"transitions counted {boiler.coverage.transitions}" in words
    assert "Report boiler.json" in words
    assert re.search(r"sigmaq \d+\.\d+", words)


def test_a_solution_without_any_visit_still_renders_every_plot(table1: Report) -> None:
    def empty(s: Solution) -> Solution:
        cells = [
            c.model_copy(update={"visits": 0, "action_visits": [0] * len(c.action_visits)})
            for c in s.cells
        ]
        return s.model_copy(update={"cells": cells})

    report = table1.model_copy(update={"solutions": [empty(s) for s in table1.solutions]})
    page = _Page(render_report(report))
    assert len(page.svgs) == 6
    assert page.words.count("The policy does what the operators do in every visited cell.") == 3


def test_the_behaviour_policy_and_the_shift_are_read_from_the_visits(table1: Report) -> None:
    # Table 1's data: in state 1, action 1 was tried 2 times and action 2 3 times (NOTES.md).
    solution = table1.solutions[0]
    arrays = cell_arrays(solution)
    cell = solution.cells[0]
    by_hand = [n / cell.visits for n in cell.action_visits]
    assert arrays.behaviour[0] == pytest.approx(by_hand)
    tv = 0.5 * sum(abs(p - b) for p, b in zip(cell.probs, by_hand, strict=True))
    assert arrays.shift[0] == pytest.approx(tv)


def test_a_map_averages_the_other_dimensions_weighted_by_visits() -> None:
    # A 2 × 2 × 2 grid mapped over dims 0 (x) and 2 (y): dim 1 is averaged, weighted by visits.
    index = np.array([[i, j, k] for i in range(2) for j in range(2) for k in range(2)])
    values = np.array([0.2, 1.0, 0.6, np.nan, 0.0, 0.0, 1.0, 0.5])
    weights = np.array([1.0, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0, 5.0])
    mean, total = project(values, weights, index, MapAxes(x=0, y=2, shape=(2, 2, 2)))
    # mean[k, i]. (0, 0): cells 0 and 2, (0.2·1 + 0.6·3) / 4; (1, 0): cell 1 (cell 3 is NaN);
    # (0, 1): no weight at all; (1, 1): cell 7 only.
    assert mean[0, 0] == pytest.approx(0.5)
    assert mean[1, 0] == pytest.approx(1.0)
    assert np.isnan(mean[0, 1])
    assert mean[1, 1] == pytest.approx(0.5)
    assert total.tolist() == [[4.0, 0.0], [6.0, 5.0]]


def test_the_frontier_is_the_empty_cells_sharing_a_face_with_data() -> None:
    total = np.array([[0, 0, 0], [0, 3, 0], [0, 0, 0]], dtype=float)
    assert frontier(total).astype(int).tolist() == [[0, 1, 0], [1, 0, 1], [0, 1, 0]]


def test_map_dimensions_must_name_the_grid(boiler: Report) -> None:
    assert map_axes(boiler, ["steam_flow"]).y is None
    names = [d.name for d in boiler.dims]
    msg = f"map dimensions must be one or two of {names!r}, got ['flow']"
    with pytest.raises(ValueError, match=f"^{re.escape(msg)}$"):
        map_axes(boiler, ["flow"])


def test_sigmaq_report_renders_a_report_file(tmp_path: Path, table1: Report) -> None:
    src, out = tmp_path / "r.json", tmp_path / "r.html"
    src.write_text(table1.model_dump_json())
    assert main(["report", str(src), "--html", str(out)]) == 0
    assert "Report r.json" in _Page(out.read_text()).words


def test_sigmaq_solve_writes_the_page_beside_the_report(tmp_path: Path) -> None:
    out = tmp_path / "t1.html"
    code = main(
        ["solve", str(EXAMPLES / "table1.csv"), "--spec", str(EXAMPLES / "table1.json"),
         "--out", str(tmp_path / "t1.json"), "--html", str(out), "--quiet"]
    )  # fmt: skip
    assert code == 0
    assert len(_Page(out.read_text()).svgs) == 4


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "cannot read '{path}': No such file or directory"),
        (
            "{",
            "'{path}' is not a SigmaQ report (1 problem(s); the document: Invalid JSON: "
            "EOF while parsing an object at line 1 column 1)",
        ),
        (
            '{"spec": 1}',
            "'{path}' is not a SigmaQ report (9 problem(s); spec: Input should be an object)",
        ),
    ],
)
def test_sigmaq_report_refuses_what_is_not_a_report_with_exit_code_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None, message: str
) -> None:
    path = tmp_path / "in.json"
    if content is not None:
        path.write_text(content)
    assert main(["report", str(path), "--html", str(tmp_path / "o.html")]) == 2
    assert capsys.readouterr().err == f"sigmaq: error: {message.format(path=path)}\n"
    assert not (tmp_path / "o.html").exists()


def test_the_api_serves_the_page_of_a_solved_policy(client: TestClient) -> None:
    dataset = upload(client, chain_log())
    assert dataset.status_code == 201, dataset.text
    model = client.post(
        "/v1/models",
        json={"dataset_id": dataset.json()["id"], "grid": GRID, "estimator": ESTIMATOR},
    )
    assert model.status_code == 201, model.text
    accepted = client.post(
        "/v1/policies", json={"model_id": model.json()["id"], "gamma": GAMMA, "xi": [0.0, 1.0]}
    ).json()
    assert wait_job(client, accepted["job_id"])["status"] == "succeeded"
    response = client.get(f"/v1/policies/{accepted['id']}/report.html")
    assert response.status_code == 200
    assert response.headers["content-type"] == "text/html; charset=utf-8"
    report = Report.model_validate_json(client.get(f"/v1/policies/{accepted['id']}").content)
    expected = render_report(report, source=f"policy {accepted['id']}")
    assert _unstamped(response.text) == _unstamped(expected)
    # Two policy maps, coverage, actions, curve, and the model check (held-out: always run).
    assert len(_Page(response.text).svgs) == 6


def _unstamped(html: str) -> str:
    """The page without its rendering time."""
    stamp = r"rendered \d{4}-\d\d-\d\d \d\d:\d\d UTC"
    assert re.search(stamp, html) is not None
    return re.sub(stamp, "rendered <time>", html)


def test_the_page_of_an_unknown_policy_is_a_404(client: TestClient) -> None:
    body = problem(client.get("/v1/policies/policy-nope/report.html"), 404)
    assert "policy-nope" in body["detail"]


def test_the_docs_pages_load_their_assets_from_the_service(client: TestClient) -> None:
    for page, assets in (
        ("/docs", ["/docs-assets/swagger-ui-bundle.js", "/docs-assets/swagger-ui.css"]),
        ("/redoc", ["/docs-assets/redoc.standalone.js"]),
    ):
        html = client.get(page).text
        assert re.findall(r"https?://", html) == []
        for asset in assets:
            assert asset in html
            assert client.get(asset).status_code == 200
