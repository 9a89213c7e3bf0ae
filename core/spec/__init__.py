"""User-facing specifications: how to read a log, the grid, the estimator and the solve.

One set of pydantic v2 models, shared by the CLI and the HTTP API so that a specification is
validated in one place and appears once in the OpenAPI document. Every model forbids unknown
keys (a typo is an error, not a silently ignored option) and rejects NaN and infinity.

:func:`load_spec` reads a :class:`PipelineSpec` from a JSON or YAML file; :func:`parse_spec`
validates an already-parsed mapping; :func:`parse_document` parses any spec text with bounds on
its size and nesting depth. Both raise :class:`~core.errors.SpecError` whose message
lists every problem as ``location: what was expected, got what was found``, for example
``grid.dims[1].bins: must be ≥ 1, got 0``.

The package holds one module per spec family: :mod:`~core.spec.log`, :mod:`~core.spec.grid`,
:mod:`~core.spec.estimator`, :mod:`~core.spec.solve` and :mod:`~core.spec.pipeline` (the
whole spec and its loaders); :mod:`~core.spec.error_text` renders pydantic errors.
"""

from core.spec.document import (
    MAX_DEPTH,
    parse_document,
)
from core.spec.error_text import (
    format_validation_error,
)
from core.spec.estimator import (
    DirichletSpec,
    EstimatorSpec,
    FrequentistSpec,
    MeanRewardsSpec,
    NormalGammaRewardsSpec,
    NormalRewardsSpec,
    RewardsSpec,
    TransitionsSpec,
)
from core.spec.grid import (
    ActionBins,
    Dim,
    DiscreteBins,
    DiscreteDim,
    EdgesBins,
    EdgesDim,
    GridSpec,
    QuantileBins,
    QuantileDim,
    UniformBins,
    UniformDim,
)
from core.spec.improvement import ImprovementSpec, MethodName, Objective
from core.spec.log import (
    AlignSpec,
    LogSpec,
    split_reference,
)
from core.spec.pipeline import (
    GridMismatch,
    PipelineSpec,
    load_spec,
    parse_spec,
)
from core.spec.solve import (
    DEFAULT_GAMMA,
    DEFAULT_XI,
    EpisodesStart,
    SolveSpec,
    StartSpec,
    StatesStart,
    UniformStart,
)

__all__ = [
    "DEFAULT_GAMMA",
    "DEFAULT_XI",
    "MAX_DEPTH",
    "ActionBins",
    "AlignSpec",
    "Dim",
    "DirichletSpec",
    "DiscreteBins",
    "DiscreteDim",
    "EdgesBins",
    "EdgesDim",
    "EpisodesStart",
    "EstimatorSpec",
    "FrequentistSpec",
    "GridMismatch",
    "GridSpec",
    "ImprovementSpec",
    "LogSpec",
    "MeanRewardsSpec",
    "MethodName",
    "NormalGammaRewardsSpec",
    "NormalRewardsSpec",
    "Objective",
    "PipelineSpec",
    "QuantileBins",
    "QuantileDim",
    "RewardsSpec",
    "SolveSpec",
    "StartSpec",
    "StatesStart",
    "TransitionsSpec",
    "UniformBins",
    "UniformDim",
    "UniformStart",
    "format_validation_error",
    "load_spec",
    "parse_document",
    "parse_spec",
    "split_reference",
]
