"""Every warning code SigmaQ emits, with what it means and what to do about it.

One registry, :data:`WARNING_CODES`, so that a message, the HTML page's remedy column and
``docs/warnings.md`` (written by ``docs/make_warnings.py`` from :func:`warnings_markdown`, and
checked by a test) say the same thing. An emitted message is the finding followed by the remedy
(:func:`warning_message`): whoever reads a report, a model summary or a dataset summary, in
whatever client, learns what to do without looking anything up. Nothing here imports the rest
of core, so the log readers and the report can both use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "REMEDY_PREFIX",
    "WARNING_CODES",
    "WarningCode",
    "warning_detail",
    "warning_message",
    "warnings_markdown",
]

Where = Literal["dataset", "model", "report", "solution"]

REMEDY_PREFIX = " What to do: "
"""Separates the finding from the remedy in an emitted message."""


@dataclass(frozen=True)
class WarningCode:
    """One warning code.

    Attributes:
        code: The code (kebab case), as in ``warnings[].code`` of a report.
        where: Where it appears: a dataset's summary, a model's summary (and its reports), a
            report, or one solution (one ξ) of a report.
        meaning: What it tells, in one sentence.
        remedy: What to do about it, in one or two sentences.
    """

    code: str
    where: Where
    meaning: str
    remedy: str


_CODES = (
    WarningCode(
        "dropped-rows",
        "dataset",
        "Rows of the log were dropped (invalid values, with `invalid: drop`).",
        "Check the dropped rows' reasons; fix the export or the column mapping if they are "
        "more than a few.",
    ),
    WarningCode(
        "one-episode",
        "dataset",
        "The log has no episode key, end flags or episode gap, so it is read as one episode.",
        "Name the episode column, the terminated/truncated flags or an episode_gap in the log "
        "spec, or confirm that the log is one continuous run.",
    ),
    WarningCode(
        "no-transitions",
        "dataset",
        "No row carries a transition (an action and a known or terminal successor).",
        "Check the action and state columns and the layout (timeseries or transitions) of the "
        "log spec.",
    ),
    WarningCode(
        "unvisited",
        "model",
        "Some cells have no data, or some actions were never tried in visited cells.",
        "Defer to the operators there (use the behaviour policy in unvisited cells), or "
        "coarsen the grid so that every cell has data.",
    ),
    WarningCode(
        "clipped",
        "model",
        "State values outside the grid were counted in its border cells.",
        "Widen the grid's range (low/high or edges) so that the operating range is inside it.",
    ),
    WarningCode(
        "model-check",
        "report",
        "The model does not reproduce the returns of held-out episodes.",
        "Do not trust its value figures: refine the grid (the plant is not Markov on this one) "
        "or collect more data.",
    ),
    WarningCode(
        "no-model-check",
        "report",
        "Nothing checked the model against observed returns: too few held-out episodes.",
        "Log more (or longer) runs and solve again.",
    ),
    WarningCode(
        "diagonal-evaluation",
        "report",
        "σ comes from the diagonal propagation, which ignores correlations.",
        "Use a coarser grid (fewer cells) so that the full covariance can be evaluated; until "
        "then the figures are no guarantee.",
    ),
    WarningCode(
        "start",
        "report",
        "No episode has a recorded first state, so the start distribution was assumed.",
        "Record the episodes' first states, or give the start states in the solve spec "
        "(solve.start).",
    ),
    WarningCode(
        "untried-actions",
        "solution",
        "The policy picks actions the operators never used in some cells.",
        "Restrict the policy to the operators' actions there, or collect data with those "
        "actions before deploying.",
    ),
    WarningCode(
        "not-converged",
        "solution",
        "The solver stopped before meeting its tolerance.",
        "Raise max_iterations or loosen the tolerance and solve again before reading the figures.",
    ),
    WarningCode(
        "no-gain",
        "solution",
        "The policy is not shown to beat today's operation at this ξ.",
        "Keep today's operation, or collect more data where the policy departs from it and "
        "solve again.",
    ),
    WarningCode(
        "contradicted",
        "solution",
        "The held-out data rule out the model's claimed improvement.",
        "Do not deploy; check the grid for a hidden state variable and whether the operation "
        "changed during the log.",
    ),
)

WARNING_CODES: dict[str, WarningCode] = {c.code: c for c in _CODES}
"""Every warning code, by code."""


def warning_message(code: str, detail: str) -> str:
    """The emitted message: the finding ``detail``, then the code's remedy.

    Args:
        code: A registered code.
        detail: What was found, and where (no trailing full stop needed).

    Returns:
        ``"<detail>. What to do: <remedy>"``.

    Raises:
        KeyError: ``code`` is not registered (a bug: every emitted code must be).
    """
    return detail.rstrip(". ") + "." + REMEDY_PREFIX + WARNING_CODES[code].remedy


def warning_detail(message: str) -> str:
    """The finding of an emitted message, without the remedy (for a page with a remedy column)."""
    return message.split(REMEDY_PREFIX, 1)[0]


def warnings_markdown() -> str:
    """``docs/warnings.md``: the registry as a Markdown table, grouped by where codes appear."""
    lines = [
        "# Warning codes",
        "",
        "Generated from `core/warning_codes.py` by `python docs/make_warnings.py`; a test fails",
        "when this file and the registry differ. Every emitted message ends with the remedy",
        'below, after "What to do:".',
        "",
        "| Code | Where | Meaning | What to do |",
        "|---|---|---|---|",
    ]
    lines += [f"| `{c.code}` | {c.where} | {c.meaning} | {c.remedy} |" for c in _CODES]
    return "\n".join(lines) + "\n"
