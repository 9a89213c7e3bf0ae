"""What a reader should do about each warning code of a report."""

from __future__ import annotations

__all__ = ["REMEDIES", "remedy"]

REMEDIES: dict[str, str] = {
    "untried-actions": (
        "The policy picks actions the operators never used in these cells; their value rests "
        "on the prior alone. Restrict the policy to the operators' actions there, or collect "
        "data with those actions before deploying."
    ),
    "unvisited": (
        "Cells without data carry no evidence. Defer to the operators there (use the "
        "behaviour policy in unvisited cells), or coarsen the grid so that every cell has data."
    ),
    "clipped": (
        "Values outside the grid were counted in its border cells. Widen the grid's range "
        "(low/high or edges) so that the operating range is inside it."
    ),
    "not-converged": (
        "The numbers are not final. Raise the solver's iteration limit or loosen its "
        "tolerance, and solve again before reading the figures."
    ),
    "model-check": (
        "The model does not reproduce the held-out returns: its value figures are not to be "
        "trusted. Refine the grid (the plant is not Markov on this one) or collect more data."
    ),
    "no-model-check": (
        "Nothing checked the model against observed returns. Solve with a hold-out fraction "
        "(--holdout 0.2) on a log with enough episodes."
    ),
    "diagonal-evaluation": (
        "σ comes from the diagonal propagation and is too small to guarantee anything. Use a "
        "coarser grid (fewer cells) so that the full covariance can be evaluated."
    ),
    "no-gain": (
        "Do not deploy on this evidence: keep today's operation, or collect more data where "
        "the policy departs from it and solve again."
    ),
    "start": (
        "The start distribution was assumed. Record the episodes' first states, or give the "
        "start states in the solve specification."
    ),
}

_UNKNOWN = "See the message; this code has no recorded remedy yet."


def remedy(code: str) -> str:
    """The remedy for warning ``code`` (a generic sentence for a code not in the table)."""
    return REMEDIES.get(code, _UNKNOWN)
