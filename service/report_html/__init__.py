"""A report as one self-contained HTML page that a review board can read and file.

:func:`render_report` turns a :class:`core.report.Report` into HTML: jinja2 fills the
template (package data, autoescaped), matplotlib draws the plots as inline SVG, and the CSS
is inline. The page loads nothing: no script, font, image or style sheet from anywhere.
"""

from __future__ import annotations

import datetime
import json
import platform
from collections.abc import Sequence
from importlib import metadata
from typing import Any

import jinja2

from core.grid import AUTO_NOTE
from core.report import Report, ReportWarning, Solution
from core.warning_codes import warning_detail
from service.report_html import _plots
from service.report_html._improvement import improvement_of
from service.report_html._maps import departures, map_axes
from service.report_html._remedies import remedy

__all__ = ["render_report"]

_ENV = jinja2.Environment(
    loader=jinja2.PackageLoader("service.report_html", "templates"),
    autoescape=True,
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
)


def _num(value: float | None, digits: int = 4) -> str:
    """A figure for the page: ``digits`` significant digits, an en dash for a missing one."""
    if value is None:
        return "–"
    return f"{value:.{digits}g}"


def _signed(value: float | None, digits: int = 4) -> str:
    return "–" if value is None else f"{value:+.{digits}g}"


_ENV.filters["num"] = _num
_ENV.filters["signed"] = _signed


def _headline(solution: Solution) -> dict[str, Any]:
    """What the page says first about ``solution``: its improvement block (the verdict)."""
    s = solution.summary
    return {
        "solution": solution,
        "summary": s,
        "improvement": improvement_of(solution),
        "guarantee": s.evaluation == "full",
    }


def _versions() -> dict[str, str]:
    names = ["sigmaq", "numpy", "scipy", "pydantic", "matplotlib", "jinja2"]
    found = {}
    for name in names:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    found["python"] = platform.python_version()
    return found


def _warning_row(xi: float | None, w: ReportWarning) -> dict[str, Any]:
    """One row of the warnings table: the finding and, in its own column, the remedy."""
    return {"xi": xi, "w": w, "finding": warning_detail(w.message), "remedy": remedy(w.code)}


def render_report(
    report: Report, *, map_dims: Sequence[str] | None = None, source: str | None = None
) -> str:
    """The HTML review page of ``report``.

    Args:
        report: The report (as ``sigmaq solve`` writes it, or the API returns it).
        map_dims: One or two state keys the maps show, the other dimensions marginalised
            (visits-weighted); default the grid's first two.
        source: Where the report came from (a file name or a policy id), printed in the
            record section.

    Returns:
        The page, a complete HTML document.

    Raises:
        ValueError: ``map_dims`` names no dimension of the grid.
    """
    axes = map_axes(report, map_dims)
    first = report.solutions[0]
    warnings: list[dict[str, Any]] = [_warning_row(None, w) for w in report.warnings]
    warnings += [_warning_row(s.xi, w) for s in report.solutions for w in s.warnings]
    policies = [
        {
            "solution": s,
            "map": _plots.departure_map(report, s, axes),
            "departures": departures(report, s),
        }
        for s in report.solutions
    ]
    context = {
        "report": report,
        "source": source,
        "headlines": [_headline(s) for s in report.solutions],
        "curve": _plots.curve_plot(report) if report.curve else None,
        "policies": policies,
        "map_names": [report.dims[i].name for i in (axes.x, axes.y) if i is not None],
        "other_names": [d.name for k, d in enumerate(report.dims) if k not in (axes.x, axes.y)],
        "coverage_map": _plots.coverage_map(report, first, axes),
        "action_plot": _plots.action_plot(report, report.solutions),
        "model_check_plot": _plots.model_check_plot(report.model_check),
        "warnings": warnings,
        "auto_grid": [f"{d.name}: {d.note}" for d in report.dims if d.note.startswith(AUTO_NOTE)],
        "spec": json.dumps(report.spec.model_dump(mode="json"), indent=2, ensure_ascii=False),
        "versions": _versions(),
        "rendered": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
    return _ENV.get_template("report.html.j2").render(context)
