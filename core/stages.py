"""The names of the stages that long work reports, so the CLI and the job resource agree.

A run goes ``read`` (parse the log), ``grid`` (the pass that fits the edges, when the grid
needs the data), ``count`` (the counting pass), ``fit`` (the estimate), ``solve ξ k of n``,
``evaluate`` (the chosen and the operators' policies) and ``check`` (held-out validation).
The improvement objective chooses all ξ of a sweep at once (``solve ξ 1-n of n``) and
validates each choice before the final evaluation, so its order is fit, solve, check,
evaluate.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = [
    "CHECK",
    "COUNT",
    "EVALUATE",
    "FIT",
    "GRID",
    "READ",
    "StageCallback",
    "fit_stages",
    "solve_stage",
]

StageCallback = Callable[[str], None]
"""Called with a stage name when the stage begins; if it raises, the work stops."""

READ = "read"
GRID = "grid"
COUNT = "count"
FIT = "fit"
EVALUATE = "evaluate"
CHECK = "check"


def solve_stage(first: int, n: int, last: int | None = None) -> str:
    """``solve ξ k of n``, or ``solve ξ k-m of n`` for ξ values solved together (1-based)."""
    if last is None or last == first:
        return f"solve ξ {first} of {n}"
    return f"solve ξ {first}-{last} of {n}"


def fit_stages(
    stage: StageCallback, then: Callable[[str, int], None] | None = None
) -> Callable[[str, int], None]:
    """A ``fit_model`` progress callback that also tells ``stage`` when a pass begins.

    ``fit_model`` reports ``(pass, rows)`` after each chunk with pass ``"grid"`` or
    ``"counts"``; the first report of a pass starts stage ``grid`` or ``count``.

    Args:
        stage: Told ``grid`` and ``count``.
        then: Called with every report as well (the caller's own progress), if given.
    """
    told: list[str] = []

    def on_rows(name: str, rows: int) -> None:
        step = COUNT if name == "counts" else GRID
        if told[-1:] != [step]:
            told.append(step)
            stage(step)
        if then is not None:
            then(name, rows)

    return on_rows
