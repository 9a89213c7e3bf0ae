"""The report's plots as inline SVG text (matplotlib's SVG backend, no pyplot state).

Decision: text stays text in the SVG (``svg.fonttype = 'none'``), so the page is small and
searchable and no font file is embedded or fetched; the viewer's sans-serif draws it. Each
figure gets its own ``svg.hashsalt`` so that the ids of several inline SVGs never collide.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Sequence

import matplotlib as mpl
import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from numpy.typing import NDArray

from core.report import DimInfo, ModelCheckInfo, Report, Solution
from service.report_html._maps import MapAxes, cell_arrays, frontier, project

__all__ = ["action_plot", "coverage_map", "curve_plot", "departure_map", "model_check_plot"]

# rc_context changes process-wide settings; the service renders in a thread pool.
_LOCK = threading.Lock()
_INK = "#1f2937"
_NEW = "#2563eb"
_OLD = "#d97706"
_NO_DATA = "#e5e7eb"


def _svg(fig: Figure, name: str) -> str:
    """``fig`` as an ``<svg>`` element (no XML prolog), with ids salted by ``name``."""
    out = io.StringIO()
    with _LOCK, mpl.rc_context({"svg.fonttype": "none", "svg.hashsalt": name}):
        fig.savefig(out, format="svg", metadata={"Date": None})
    text = out.getvalue()
    return text[text.index("<svg") :]


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    fig.patch.set_alpha(0.0)
    return fig


def curve_plot(report: Report) -> str:
    """Guaranteed and expected start value against Φ(ξ), the operators' value as a line."""
    fig = _figure(6.4, 3.4)
    ax = fig.add_subplot()
    points = sorted(report.curve, key=lambda p: p.confidence)
    phi = [p.confidence for p in points]
    ax.plot(phi, [p.guaranteed for p in points], "o-", color=_NEW, label="guaranteed (Q − ξσ)")
    ax.plot(phi, [p.expected for p in points], "s--", color=_INK, label="expected")
    behaviour = report.solutions[0].summary.behaviour.expected
    ax.axhline(behaviour, color=_OLD, lw=2, label="operators today (expected)")
    ax.set_xlabel("confidence Φ(ξ)")
    ax.set_ylabel("start value")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return _svg(fig, "curve")


def _ticks(dim: DimInfo, n: int) -> tuple[list[float], list[str]]:
    if dim.values is not None:
        return [i + 0.5 for i in range(n)], [f"{v:g}" for v in dim.values]
    edges = dim.edges or []
    return list(range(len(edges))), [f"{e:.4g}" for e in edges]


def _map(
    report: Report,
    axes: MapAxes,
    grid: NDArray[np.float64],
    total: NDArray[np.float64],
    *,
    name: str,
    label: str,
    log: bool,
) -> str:
    """A heat map of ``grid`` (shape ``(ny, nx)``) with no-data cells grey, frontier outlined."""
    ny, nx = grid.shape
    fig = _figure(6.4, 1.9 if axes.y is None else 4.6)
    ax = fig.add_subplot()
    ax.set_facecolor(_NO_DATA)
    masked = np.ma.masked_invalid(np.where(total > 0, grid, np.nan))
    low, top = (float(masked.min()), float(masked.max())) if masked.count() else (1.0, 1.0)
    if log and top >= 10 * max(low, 1.0):
        norm = LogNorm(vmin=max(low, 1.0), vmax=top)
        mesh = ax.pcolormesh(masked, cmap="viridis", norm=norm, edgecolors="white", lw=0.5)
    else:
        # Counts within a factor of 10 of each other read better on a linear scale from 0.
        vmax = top if log else 1.0
        mesh = ax.pcolormesh(masked, cmap="viridis", vmin=0, vmax=vmax, edgecolors="white", lw=0.5)
    fig.colorbar(mesh, ax=ax, label=label)
    for y, x in zip(*np.nonzero(frontier(total)), strict=True):
        ax.add_patch(
            mpl.patches.Rectangle((x, y), 1, 1, fill=False, ec="#dc2626", lw=1.2, hatch="//")
        )
    xdim = report.dims[axes.x]
    ticks, labels = _ticks(xdim, nx)
    ax.set_xticks(ticks, labels, rotation=45 if len(labels) > 8 else 0, fontsize="small")
    ax.set_xlabel(xdim.name)
    if axes.y is None:
        ax.set_yticks([])
    else:
        ydim = report.dims[axes.y]
        ticks, labels = _ticks(ydim, ny)
        ax.set_yticks(ticks, labels, fontsize="small")
        ax.set_ylabel(ydim.name)
    ax.set_xlim(0, nx)
    ax.set_ylim(0, ny)
    return _svg(fig, name)


def departure_map(report: Report, solution: Solution, axes: MapAxes) -> str:
    """The share of the operators' decisions the policy changes, per map cell."""
    arrays = cell_arrays(solution)
    shift, total = project(arrays.shift, arrays.visits, arrays.index, axes)
    return _map(
        report,
        axes,
        shift,
        total,
        name=f"departure-{solution.xi:g}",
        label="probability shift",
        log=False,
    )


def coverage_map(report: Report, solution: Solution, axes: MapAxes) -> str:
    """Observed transitions per map cell (log colour scale), the data's frontier outlined."""
    arrays = cell_arrays(solution)
    _, total = project(arrays.visits, arrays.visits, arrays.index, axes)
    return _map(report, axes, total, total, name="coverage", label="visits", log=True)


def action_plot(report: Report, solutions: Sequence[Solution]) -> str:
    """Per action: the operators' share of the decisions and each policy's (visits-weighted)."""
    arrays = [cell_arrays(s) for s in solutions]
    visits = arrays[0].visits
    labels = [a.label if a.label is not None else f"{a.value:g}" for a in report.actions]
    n = max(visits.sum(), 1.0)
    series = [("operators", arrays[0].action_visits.sum(axis=0) / n)]
    series += [
        (f"policy ξ = {s.xi:g}", (a.probs * visits[:, None]).sum(axis=0) / n)
        for s, a in zip(solutions, arrays, strict=True)
    ]
    fig = _figure(6.4, 3.0)
    ax = fig.add_subplot()
    width = 0.8 / len(series)
    x = np.arange(len(labels))
    for k, (name, share) in enumerate(series):
        color = _OLD if k == 0 else mpl.colormaps["Blues"](0.45 + 0.5 * k / len(series))
        ax.bar(x + (k - (len(series) - 1) / 2) * width, share, width, label=name, color=color)
    counts = arrays[0].action_visits.sum(axis=0)
    ax.set_xticks(x, [f"{lab}\n({int(n)} visits)" for lab, n in zip(labels, counts, strict=True)])
    ax.set_ylabel("share of decisions")
    ax.set_ylim(0, 1)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))  # off the bars
    return _svg(fig, "actions")


def model_check_plot(check: ModelCheckInfo) -> str | None:
    """Predicted and observed return of the behaviour policy with 95 % intervals; None if unrun."""
    if check.predicted is None or check.observed_mean is None:
        return None
    observed = f"observed ({check.sample})"
    rows = [
        ("model prediction", check.predicted, 1.96 * (check.predicted_sigma or 0.0), _INK),
        (observed, check.observed_mean, 1.96 * (check.observed_se or 0.0), _OLD),
    ]
    fig = _figure(6.4, 2.0)
    ax = fig.add_subplot()
    if check.tail:
        # The check allows truncated returns this much on top of the statistical intervals.
        tail = check.tail
        ax.barh(0, 2 * tail, left=check.predicted - tail, height=0.35, color=_NO_DATA,
                label=f"truncation allowance ± {tail:.3g}")  # fmt: skip
        ax.legend(fontsize="small", loc="lower right")
    for k, (_, mid, half, color) in enumerate(rows):
        ax.errorbar(mid, k, xerr=half, fmt="o", color=color, capsize=6, lw=2)
        ax.annotate(f"{mid:.4g} ± {half:.3g}", (mid, k), xytext=(0, 8), textcoords="offset points",
                    ha="center", fontsize="small")  # fmt: skip
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel(f"discounted return from the episodes' starts (γ = {check.gamma:g})")
    ax.grid(axis="x", alpha=0.3)
    return _svg(fig, "model-check")
