"""The whole pipeline specification, and reading it from a file or a mapping.

:func:`load_spec` reads a :class:`PipelineSpec` from a JSON or YAML file; :func:`parse_spec`
validates an already-parsed mapping. Both raise :class:`~core.errors.SpecError` whose message
lists every problem as ``location: what was expected, got what was found``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Self

from pydantic import (
    Field,
    ValidationError,
    model_validator,
)

from core.errors import SpecError
from core.spec._base import SpecModel
from core.spec.document import parse_document
from core.spec.error_text import format_validation_error, shorten
from core.spec.estimator import EstimatorSpec
from core.spec.grid import GridSpec
from core.spec.log import LogSpec
from core.spec.solve import SolveSpec, StatesStart

__all__ = ["GridMismatch", "PipelineSpec", "load_spec", "parse_spec"]


class PipelineSpec(SpecModel):
    """A whole run: read the log, discretise it, estimate the model and solve it."""

    log: LogSpec = Field(
        description="How to read the log.",
        examples=[
            {
                "format": "csv",
                "layout": "transitions",
                "state": ["s"],
                "next_state": ["s_next"],
                "action": "a",
                "reward": "r",
            }
        ],
    )
    grid: GridSpec | None = Field(
        default=None,
        description=(
            "How to discretise the state (and action); default an automatic grid: a "
            "dimension with few distinct values keeps them, the others get equal-frequency "
            "bins, at most 4096 cells and one cell per 20 rows; the report's spec then holds "
            "the edges chosen."
        ),
        examples=[{"dims": [{"name": "s", "kind": "discrete"}]}],
    )
    estimator: EstimatorSpec = Field(
        default_factory=EstimatorSpec,
        description="How to estimate P and R with uncertainty.",
        examples=[
            {"transitions": {"kind": "dirichlet", "alpha": 1.0}, "rewards": {"kind": "mean"}}
        ],
    )
    solve: SolveSpec = Field(
        default_factory=SolveSpec,
        description="What to solve; default every solve option at its default.",
        examples=[{"xi": 1.0, "gamma": 0.975, "method": "full", "policy": "stochastic"}],
    )

    @model_validator(mode="after")
    def _check_grid_matches_log(self) -> Self:
        """Require one grid dimension per state key, and no other."""
        problems = [] if self.grid is None else GridMismatch.of(self.grid, self.log).problems
        start = self.solve.start
        if isinstance(start, StatesStart):
            width = start.width_problem(self.log.state, location="solve.start")
            problems += [] if width is None else [width]
        if problems:
            raise ValueError("; ".join(problems))
        return self


@dataclass(frozen=True)
class GridMismatch:
    """How a grid's dimensions differ from a log's state keys (the rule is: one per key).

    Attributes:
        unknown: Grid dimensions that are not state keys of the log.
        uncovered: State keys without a grid dimension.
        log_state: The log's state keys.
    """

    unknown: list[str]
    uncovered: list[str]
    log_state: list[str]

    @classmethod
    def of(cls, grid: GridSpec, log: LogSpec) -> GridMismatch:
        """Compare ``grid`` with ``log``."""
        names = [d.name for d in grid.dims]
        unknown = [n for n in names if n not in log.state]
        uncovered = [s for s in log.state if s not in names]
        return cls(unknown, uncovered, list(log.state))

    @property
    def problems(self) -> list[str]:
        """One sentence per kind of mismatch; empty when the grid matches."""
        out = []
        if self.unknown:
            out.append(
                f"grid dimensions {self.unknown!r} are not state keys of the log {self.log_state!r}"
            )
        if self.uncovered:
            out.append(f"state keys {self.uncovered!r} have no grid dimension")
        return out


def load_spec(path: str | Path) -> PipelineSpec:
    """Read and validate a pipeline specification from a JSON or YAML file.

    Files ending in ``.json`` are parsed as JSON; anything else as YAML (a superset of JSON).

    Args:
        path: The file.

    Returns:
        The validated specification.

    Raises:
        SpecError: The file cannot be read or parsed, nests deeper than
            :data:`~core.spec.document.MAX_DEPTH` levels, or the specification is invalid; the
            message lists every problem with its location.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        msg = f"Cannot read the specification {str(path)!r}: {err}"
        raise SpecError(msg, file=str(path)) from None
    syntax: Literal["json", "yaml"] = "json" if path.suffix.lower() == ".json" else "yaml"
    data = parse_document(text, syntax=syntax, source=repr(str(path)))
    return parse_spec(data, source=str(path))


def parse_spec(data: Any, *, source: str = "specification") -> PipelineSpec:
    """Validate an already-parsed specification (a mapping from JSON or YAML).

    Args:
        data: The parsed document.
        source: What to call it in error messages (a file name, "request body", ...).

    Returns:
        The validated specification.

    Raises:
        SpecError: The document is not a mapping or the specification is invalid.
    """
    if not isinstance(data, Mapping):
        msg = (
            f"Invalid {source}: expected a mapping with keys log, grid, estimator, solve, "
            f"got {shorten(data)}"
        )
        raise SpecError(msg, source=source)
    try:
        return PipelineSpec.model_validate(data)
    except ValidationError as err:
        problems = format_validation_error(err, PipelineSpec)
        msg = f"Invalid {source}:\n" + "\n".join(f"  {p}" for p in problems)
        raise SpecError(msg, source=source, problems=problems) from None
