"""The grid: bins per state dimension and the action mapping."""

from __future__ import annotations

import itertools
from typing import Annotated, Literal, Self

from pydantic import (
    Field,
    field_validator,
    model_validator,
)

from core.spec._base import SpecModel

__all__ = [
    "ActionBins",
    "Dim",
    "DiscreteBins",
    "DiscreteDim",
    "EdgesBins",
    "EdgesDim",
    "GridSpec",
    "QuantileBins",
    "QuantileDim",
    "UniformBins",
    "UniformDim",
]


_BINS = Field(ge=1, description="Number of bins.", examples=[6])


class UniformBins(SpecModel):
    """Equal-width bins over ``[low, high]``; values outside go to the border bins.

    A missing ``low`` (``high``) is taken from the data as its 0.5 % (99.5 %) quantile: a
    robust range that a few outliers or sensor spikes cannot stretch, while clipping at most
    1 % of the values into the border bins (the report counts them).
    """

    kind: Literal["uniform"] = Field(description="Bin kind.", examples=["uniform"])
    bins: int = _BINS
    low: float | None = Field(
        default=None,
        description="Lower end of the range; default the 0.5 % quantile of the data.",
        examples=[80.0],
    )
    high: float | None = Field(
        default=None,
        description="Upper end of the range; default the 99.5 % quantile of the data.",
        examples=[140.0],
    )

    @model_validator(mode="after")
    def _check_range(self) -> Self:
        """Require ``low < high`` when both are given."""
        if self.low is not None and self.high is not None and not self.low < self.high:
            msg = f"low must be < high, got low={self.low!r}, high={self.high!r}"
            raise ValueError(msg)
        return self

    def min_size(self) -> int:
        """The fewest cells this dimension can have, known before the data is read."""
        return self.bins


class QuantileBins(SpecModel):
    """Equal-frequency bins: edges at the ``k/bins`` quantiles of the data."""

    kind: Literal["quantile"] = Field(description="Bin kind.", examples=["quantile"])
    bins: int = _BINS

    def min_size(self) -> int:
        """The fewest cells this dimension can have, known before the data is read."""
        return self.bins


class EdgesBins(SpecModel):
    """Explicit bin edges; values outside ``[edges[0], edges[-1]]`` go to the border bins."""

    kind: Literal["edges"] = Field(description="Bin kind.", examples=["edges"])
    edges: list[float] = Field(
        min_length=2,
        description="Strictly increasing bin edges (len(edges) - 1 bins).",
        examples=[[0.0, 20.0, 40.0, 60.0, 80.0, 100.0]],
    )

    @field_validator("edges")
    @classmethod
    def _check_increasing(cls, edges: list[float]) -> list[float]:
        """Require strictly increasing edges."""
        for i, (lo, hi) in enumerate(itertools.pairwise(edges)):
            if not lo < hi:
                msg = (
                    f"must be strictly increasing, got edges[{i}]={lo!r} and edges[{i + 1}]={hi!r}"
                )
                raise ValueError(msg)
        return edges

    def min_size(self) -> int:
        """The fewest cells this dimension can have, known before the data is read."""
        return len(self.edges) - 1


class DiscreteBins(SpecModel):
    """Integer or categorical values taken as they are, one cell per value."""

    kind: Literal["discrete"] = Field(description="Bin kind.", examples=["discrete"])
    values: list[float] | None = Field(
        default=None,
        min_length=1,
        description=(
            "The allowed values, one cell each in this order; default the distinct values seen "
            "in the data, sorted."
        ),
        examples=[[0.0, 1.0, 2.0]],
    )

    @field_validator("values")
    @classmethod
    def _check_unique(cls, values: list[float] | None) -> list[float] | None:
        """Require distinct values."""
        if values is not None and len(set(values)) != len(values):
            msg = f"must be distinct, got {values!r}"
            raise ValueError(msg)
        return values

    def min_size(self) -> int:
        """The fewest cells this dimension can have, known before the data is read.

        Without listed values the data decides, and has at least one.
        """
        return len(self.values) if self.values is not None else 1


_NAME = Field(
    min_length=1,
    description="The state dimension (a key of log.state) that this dimension bins.",
    examples=["drum_pressure"],
)


class UniformDim(UniformBins):
    """A state dimension with equal-width bins."""

    name: str = _NAME


class QuantileDim(QuantileBins):
    """A state dimension with equal-frequency bins."""

    name: str = _NAME


class EdgesDim(EdgesBins):
    """A state dimension with explicit bin edges."""

    name: str = _NAME


class DiscreteDim(DiscreteBins):
    """A state dimension with discrete values."""

    name: str = _NAME


Dim = Annotated[UniformDim | QuantileDim | EdgesDim | DiscreteDim, Field(discriminator="kind")]
ActionBins = Annotated[
    UniformBins | QuantileBins | EdgesBins | DiscreteBins, Field(discriminator="kind")
]


class GridSpec(SpecModel):
    """The discretisation: one entry per state dimension, optionally one for the action.

    The cell index is the row-major index over ``dims`` in the order given here.
    """

    dims: list[Dim] = Field(
        min_length=1,
        description="One binning per state dimension.",
        examples=[[{"name": "drum_pressure", "kind": "uniform", "bins": 6}]],
    )
    action: ActionBins | None = Field(
        default=None,
        description="Binning of a continuous action; absent = discrete actions as logged.",
        examples=[{"kind": "uniform", "bins": 5, "low": -1.0, "high": 1.0}],
    )

    @model_validator(mode="after")
    def _check_names(self) -> Self:
        """Require unique dimension names."""
        names = [d.name for d in self.dims]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            msg = f"dimension names must be unique, got {repeated!r} more than once"
            raise ValueError(msg)
        return self
