"""User-facing specifications: how to read a log, the grid, the estimator and the solve.

One set of pydantic v2 models, shared by the CLI and the HTTP API so that a specification is
validated in one place and appears once in the OpenAPI document. Every model forbids unknown
keys (a typo is an error, not a silently ignored option) and rejects NaN and infinity.

:func:`load_spec` reads a :class:`PipelineSpec` from a JSON or YAML file; :func:`parse_spec`
validates an already-parsed mapping. Both raise :class:`~core.errors.SpecError` whose message
lists every problem as ``location: what was expected, got what was found``, for example
``grid.dims[1].bins: must be ≥ 1, got 0``.
"""

from __future__ import annotations

import itertools
import json
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal, Self

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from core.errors import SpecError

if TYPE_CHECKING:
    from core.estimate import (
        DirichletTransitions,
        FrequentistTransitions,
        MeanRewards,
        NormalGammaRewards,
        NormalRewards,
    )

__all__ = [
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
    "GridSpec",
    "LogSpec",
    "MeanRewardsSpec",
    "NormalGammaRewardsSpec",
    "NormalRewardsSpec",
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
    "parse_spec",
    "split_reference",
]

# Largest MCAP record the reader accepts by default. A corrupt length field would otherwise make
# the reader try to allocate up to 2**64 bytes; 256 MiB is far above the chunk sizes that
# writers use (1–64 MiB) and small enough to fail cleanly.
DEFAULT_RECORD_SIZE_LIMIT = 256 * 1024 * 1024


class _Spec(BaseModel):
    """Base of every specification model: unknown keys and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


def split_reference(key: str) -> tuple[str | None, str]:
    """Split an MCAP field reference ``"topic:path"`` into its topic and field path.

    Args:
        key: A field path (``"pose.position[2]"``) or a topic-qualified one
            (``"/imu:linear_acceleration.x"``). Field paths never contain ``:``, topics may not
            either (ROS 2 forbids it), so the first ``:`` separates them.

    Returns:
        ``(topic, path)``; ``topic`` is ``None`` for an unqualified path.
    """
    topic, sep, path = key.partition(":")
    if not sep:
        return None, key
    return topic, path


# --------------------------------------------------------------------------------------------
# Log
# --------------------------------------------------------------------------------------------


class AlignSpec(_Spec):
    """As-of alignment of several MCAP topics onto the step clock of ``LogSpec.topic``.

    Each message on the step topic is one step at its log time ``t``. A key written as
    ``"topic:path"`` takes its value from the latest message on ``topic`` with log time in
    ``[t - tolerance, t]`` (a backward as-of join, so no value comes from the future of the
    step); when that window holds no message the step has no value for the key, which the
    reader treats like a missing value (rejected, or dropped with ``invalid: drop``).
    """

    tolerance: float = Field(
        ge=0.0,
        description=(
            "Largest age, in seconds, of a message on another topic that may still supply a "
            "value for a step (log time of the step minus log time of that message)."
        ),
        examples=[0.05],
    )


class LogSpec(_Spec):
    """How to read one log (CSV or MCAP) into the canonical transition table.

    The keys ``state``, ``next_state``, ``action``, ``reward``, ``episode``, ``time``,
    ``terminated`` and ``truncated`` name CSV columns, or, for MCAP, dotted field paths into the
    decoded message with array indices (``"pose.position[2]"``); with ``align`` they may be
    topic-qualified (``"/imu:angular_velocity.z"``).
    """

    format: Literal["csv", "mcap"] = Field(description="File format of the log.", examples=["csv"])
    layout: Literal["timeseries", "transitions"] = Field(
        default="timeseries",
        description=(
            "'timeseries': one row per step, the successor is the next row of the same episode. "
            "'transitions': every row carries its own successor in the next_state keys."
        ),
        examples=["timeseries"],
    )
    state: list[str] = Field(
        min_length=1,
        description="Keys of the state dimensions, in order; they name the grid dimensions.",
        examples=[["drum_pressure", "drum_level"]],
    )
    next_state: list[str] | None = Field(
        default=None,
        description=(
            "Keys of the successor state, in the order of 'state'. Required for, and only for, "
            "the 'transitions' layout."
        ),
        examples=[["drum_pressure_next", "drum_level_next"]],
    )
    action: str = Field(description="Key of the action.", examples=["valve_step"])
    reward: str = Field(description="Key of the reward.", examples=["reward"])
    episode: str | None = Field(
        default=None,
        description=(
            "Key of an episode identifier (any value; an episode's rows must be contiguous). "
            "Without it, episodes are split by terminated/truncated flags and episode_gap only."
        ),
        examples=["run_id"],
    )
    time: str | None = Field(
        default=None,
        description=(
            "Key of the time: seconds, ISO 8601 text (no zone = UTC) or a ROS time (sec, "
            "nanosec). CSV without it: time is NaN. MCAP without it: the log time of the step "
            "message."
        ),
        examples=["timestamp"],
    )
    terminated: str | None = Field(
        default=None,
        description=(
            "Key of a flag (true/false or 1/0): the successor of this step is a terminal state. "
            "The next row starts a new episode."
        ),
        examples=["terminated"],
    )
    truncated: str | None = Field(
        default=None,
        description=(
            "Key of a flag (true/false or 1/0): the episode was cut after this step (time limit). "
            "The next row starts a new episode."
        ),
        examples=["truncated"],
    )
    action_labels: list[str] | None = Field(
        default=None,
        min_length=1,
        description=(
            "For categorical actions logged as text: the allowed labels; the canonical action is "
            "the label's index. Without it, actions must be numeric."
        ),
        examples=[["close", "hold", "open"]],
    )
    delimiter: str = Field(
        default=",",
        min_length=1,
        max_length=1,
        description="CSV field delimiter (one character).",
        examples=[",", ";"],
    )
    decimal: str = Field(
        default=".",
        min_length=1,
        max_length=1,
        description="CSV decimal separator (one character).",
        examples=[".", ","],
    )
    header: bool = Field(
        default=True,
        description="Whether the first CSV line holds the column names.",
        examples=[True],
    )
    columns: list[str] | None = Field(
        default=None,
        min_length=1,
        description=(
            "CSV column names, in file order; required when, and only when, header is false."
        ),
        examples=[["t", "s", "a", "r"]],
    )
    episode_gap: float | None = Field(
        default=None,
        gt=0.0,
        description="A time gap larger than this many seconds starts a new episode (needs 'time').",
        examples=[60.0],
    )
    invalid: Literal["reject", "drop"] = Field(
        default="reject",
        description=(
            "Rows with NaN, infinite, missing or non-numeric values: 'reject' fails the read "
            "naming the first one; 'drop' removes them and counts them in the log statistics."
        ),
        examples=["reject"],
    )
    topic: str | None = Field(
        default=None,
        description="MCAP: the topic whose messages are the steps (one message per step).",
        examples=["/boiler/step"],
    )
    align: AlignSpec | None = Field(
        default=None,
        description=(
            "MCAP: join other topics onto the step clock; keys may then be written 'topic:path'."
        ),
        examples=[{"tolerance": 0.05}],
    )
    record_size_limit: int = Field(
        default=DEFAULT_RECORD_SIZE_LIMIT,
        ge=1,
        description=(
            "MCAP: largest record, in bytes, that the reader accepts (guards corrupt files)."
        ),
        examples=[DEFAULT_RECORD_SIZE_LIMIT],
    )

    def source_keys(self) -> list[str]:
        """Every key the log spec refers to, in role order, without repeats."""
        roles: list[str | None] = [
            *self.state,
            *(self.next_state or []),
            self.action,
            self.reward,
            self.episode,
            self.time,
            self.terminated,
            self.truncated,
        ]
        return list(dict.fromkeys(k for k in roles if k is not None))

    @model_validator(mode="after")
    def _check_consistency(self) -> Self:
        """Check the options against each other (layout, CSV options, MCAP options)."""
        problems: list[str] = []
        if len(set(self.state)) != len(self.state):
            problems.append(f"state keys must be unique, got {self.state!r}")
        if self.layout == "transitions":
            if self.next_state is None:
                problems.append("next_state is required for the 'transitions' layout")
            elif len(self.next_state) != len(self.state):
                problems.append(
                    f"next_state must have one key per state key ({len(self.state)}), "
                    f"got {len(self.next_state)}"
                )
        elif self.next_state is not None:
            problems.append("next_state is only allowed with the 'transitions' layout")
        if self.episode_gap is not None and self.time is None:
            problems.append("episode_gap needs a time key")
        if self.action_labels is not None and len(set(self.action_labels)) != len(
            self.action_labels
        ):
            problems.append(f"action_labels must be unique, got {self.action_labels!r}")
        if self.format == "csv":
            problems.extend(self._csv_problems())
        else:
            problems.extend(self._mcap_problems())
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def _is_set(self, name: str) -> bool:
        """Whether an option differs from its default (a full dump of a spec validates again)."""
        return bool(getattr(self, name) != type(self).model_fields[name].get_default())

    def _csv_problems(self) -> list[str]:
        problems = [
            f"{name} is an MCAP option; this log is csv"
            for name in ("topic", "align", "record_size_limit")
            if self._is_set(name)
        ]
        if self.delimiter == self.decimal:
            problems.append(f"delimiter and decimal must differ, got {self.delimiter!r} for both")
        if not self.header and self.columns is None:
            problems.append("columns is required when header is false")
        if self.header and self.columns is not None:
            problems.append("columns is only allowed when header is false")
        if self.columns is not None:
            missing = [k for k in self.source_keys() if k not in self.columns]
            if missing:
                problems.append(f"keys {missing!r} are not in columns {self.columns!r}")
        return problems

    def _mcap_problems(self) -> list[str]:
        problems = [
            f"{name} is a CSV option; this log is mcap"
            for name in ("delimiter", "decimal", "header", "columns")
            if self._is_set(name)
        ]
        if self.topic is None:
            problems.append("topic is required for mcap logs")
        qualified = [k for k in self.source_keys() if split_reference(k)[0] is not None]
        if qualified and self.align is None:
            problems.append(f"topic-qualified keys {qualified!r} need 'align'")
        for key in self.source_keys():
            topic, path = split_reference(key)
            if topic == "" or path == "":
                problems.append(f"key {key!r} must be 'path' or 'topic:path'")
        return problems


# --------------------------------------------------------------------------------------------
# Grid
# --------------------------------------------------------------------------------------------

_BINS = Field(ge=1, description="Number of bins.", examples=[6])


class UniformBins(_Spec):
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


class QuantileBins(_Spec):
    """Equal-frequency bins: edges at the ``k/bins`` quantiles of the data."""

    kind: Literal["quantile"] = Field(description="Bin kind.", examples=["quantile"])
    bins: int = _BINS


class EdgesBins(_Spec):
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


class DiscreteBins(_Spec):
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


class GridSpec(_Spec):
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


# --------------------------------------------------------------------------------------------
# Estimator
# --------------------------------------------------------------------------------------------


class DirichletSpec(_Spec):
    """Dirichlet posterior of the transition probabilities (paper eqs. 20–22)."""

    kind: Literal["dirichlet"] = Field(description="Estimator kind.", examples=["dirichlet"])
    alpha: float = Field(
        default=1.0,
        ge=0.0,
        description=(
            "Prior count per successor: 1 is the maximum-entropy prior, 0 the deterministic "
            "prior (only observed successors)."
        ),
        examples=[1.0],
    )

    def to_core(self) -> DirichletTransitions:
        """The matching :class:`core.estimate.DirichletTransitions`."""
        from core.estimate import DirichletTransitions

        return DirichletTransitions(alpha=self.alpha)


class FrequentistSpec(_Spec):
    """Frequentist (maximum-likelihood) transition probabilities (paper eqs. 23–24)."""

    kind: Literal["frequentist"] = Field(description="Estimator kind.", examples=["frequentist"])

    def to_core(self) -> FrequentistTransitions:
        """The matching :class:`core.estimate.FrequentistTransitions`."""
        from core.estimate import FrequentistTransitions

        return FrequentistTransitions()


class MeanRewardsSpec(_Spec):
    """Rewards by sample mean per (s, a, s'), with the standard error as uncertainty."""

    kind: Literal["mean"] = Field(description="Estimator kind.", examples=["mean"])

    def to_core(self) -> MeanRewards:
        """The matching :class:`core.estimate.MeanRewards`."""
        from core.estimate import MeanRewards

        return MeanRewards()


class NormalRewardsSpec(_Spec):
    """Normal rewards of known noise with a normal prior on the mean (conjugate posterior)."""

    kind: Literal["normal"] = Field(description="Estimator kind.", examples=["normal"])
    noise_sd: float = Field(
        gt=0.0, description="Known standard deviation of one reward.", examples=[1.0]
    )
    prior_mean: float = Field(default=0.0, description="Prior mean of the mean.", examples=[0.0])
    prior_sd: float = Field(
        default=1.0, gt=0.0, description="Prior standard deviation of the mean.", examples=[1.0]
    )

    def to_core(self) -> NormalRewards:
        """The matching :class:`core.estimate.NormalRewards`."""
        from core.estimate import NormalRewards

        return NormalRewards(
            noise_sd=self.noise_sd, prior_mean=self.prior_mean, prior_sd=self.prior_sd
        )


class NormalGammaRewardsSpec(_Spec):
    """Normal rewards of unknown mean and precision with a normal-gamma prior.

    The defaults (all 0) are the uninformed prior of the paper's section 8 (σ = ∞, α = β = 0).
    """

    kind: Literal["normal-gamma"] = Field(description="Estimator kind.", examples=["normal-gamma"])
    mu0: float = Field(default=0.0, description="Prior mean.", examples=[0.0])
    kappa0: float = Field(
        default=0.0, ge=0.0, description="Prior pseudo-count of the mean.", examples=[0.0]
    )
    alpha0: float = Field(
        default=0.0, ge=0.0, description="Prior shape of the precision.", examples=[0.0]
    )
    beta0: float = Field(
        default=0.0, ge=0.0, description="Prior rate of the precision.", examples=[0.0]
    )

    def to_core(self) -> NormalGammaRewards:
        """The matching :class:`core.estimate.NormalGammaRewards`."""
        from core.estimate import NormalGammaRewards

        return NormalGammaRewards(
            mu0=self.mu0, kappa0=self.kappa0, alpha0=self.alpha0, beta0=self.beta0
        )


TransitionsSpec = Annotated[DirichletSpec | FrequentistSpec, Field(discriminator="kind")]
RewardsSpec = Annotated[
    MeanRewardsSpec | NormalRewardsSpec | NormalGammaRewardsSpec, Field(discriminator="kind")
]


class EstimatorSpec(_Spec):
    """How transition probabilities and rewards are estimated, with their uncertainty."""

    transitions: TransitionsSpec = Field(
        default_factory=lambda: DirichletSpec(kind="dirichlet"),
        description="Estimator of P(s'|s,a).",
        examples=[{"kind": "dirichlet", "alpha": 1.0}],
    )
    rewards: RewardsSpec = Field(
        default_factory=lambda: MeanRewardsSpec(kind="mean"),
        description="Estimator of R(s,a,s').",
        examples=[{"kind": "mean"}],
    )

    def to_core(
        self,
    ) -> tuple[
        DirichletTransitions | FrequentistTransitions,
        MeanRewards | NormalRewards | NormalGammaRewards,
    ]:
        """The ``(transitions, rewards)`` estimator dataclasses of :mod:`core.estimate`."""
        return self.transitions.to_core(), self.rewards.to_core()


# --------------------------------------------------------------------------------------------
# Solve
# --------------------------------------------------------------------------------------------


class EpisodesStart(_Spec):
    """Start-state distribution: the empirical distribution of the episodes' first states."""

    kind: Literal["episodes"] = Field(description="Start kind.", examples=["episodes"])


class UniformStart(_Spec):
    """Start-state distribution: uniform over the cells that the log visits."""

    kind: Literal["uniform"] = Field(description="Start kind.", examples=["uniform"])


class StatesStart(_Spec):
    """Start-state distribution: given state vectors (binned like the data), with weights."""

    kind: Literal["states"] = Field(description="Start kind.", examples=["states"])
    states: list[list[float]] = Field(
        min_length=1,
        description="State vectors, each with one value per log.state key, in that order.",
        examples=[[[110.0, 0.2, 50.0, 210.0]]],
    )
    weights: list[float] | None = Field(
        default=None,
        description="Non-negative weights (normalised to sum 1); default equal weights.",
        examples=[[1.0]],
    )

    @model_validator(mode="after")
    def _check_weights(self) -> Self:
        """Require one non-negative weight per state and a positive total."""
        lengths = sorted({len(s) for s in self.states})
        if len(lengths) > 1:
            msg = f"states must all have the same length, got lengths {lengths!r}"
            raise ValueError(msg)
        if self.weights is None:
            return self
        if len(self.weights) != len(self.states):
            msg = (
                f"weights must have one entry per state ({len(self.states)}), "
                f"got {len(self.weights)}"
            )
            raise ValueError(msg)
        if any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
            msg = f"weights must be ≥ 0 with a positive sum, got {self.weights!r}"
            raise ValueError(msg)
        return self


StartSpec = Annotated[EpisodesStart | UniformStart | StatesStart, Field(discriminator="kind")]


class SolveSpec(_Spec):
    """The solve: confidence parameter ξ, discount γ, method, policy kind and stopping rule."""

    xi: float | list[float] = Field(
        description=(
            "Confidence parameter ξ of Q − ξσQ (ξ = 0: expectation-optimal, ξ > 0: certain, "
            "ξ < 0: optimistic); a list is a sweep, one policy per value."
        ),
        examples=[1.0, [0.0, 1.0, 2.0]],
    )
    gamma: float = Field(gt=0.0, lt=1.0, description="Discount factor, in (0, 1).", examples=[0.99])
    method: Literal["full", "diagonal", "diagonal-qm"] = Field(
        default="full",
        description="'full': full-matrix UP; 'diagonal': DUIPI; 'diagonal-qm': DUIPI-QM.",
        examples=["full"],
    )
    policy: Literal["stochastic", "deterministic"] = Field(
        default="stochastic",
        description="Stochastic certain-optimal policy (joint iteration) or a deterministic one.",
        examples=["stochastic"],
    )
    tolerance: float = Field(
        default=1e-8, gt=0.0, description="Convergence tolerance of the iteration.", examples=[1e-8]
    )
    max_iterations: int | None = Field(
        default=None,
        ge=1,
        description="Iteration cap; default chosen by the solver.",
        examples=[10000],
    )
    evaluation: Literal["auto", "full", "diagonal"] = Field(
        default="auto",
        description=(
            "How the reported σQ of the final policy is evaluated: 'full' covariance, "
            "'diagonal' propagation, or 'auto' (full-matrix where the grid is small enough, "
            "else diagonal; the report says which)."
        ),
        examples=["auto"],
    )
    start: StartSpec = Field(
        default_factory=lambda: EpisodesStart(kind="episodes"),
        description="Start-state distribution for the guaranteed value in the report.",
        examples=[{"kind": "episodes"}],
    )

    @field_validator("xi", mode="before")
    @classmethod
    def _check_xi_shape(cls, xi: Any) -> Any:
        """Give one clear message instead of one per union member for a malformed ξ."""
        is_number = isinstance(xi, int | float) and not isinstance(xi, bool)
        values = [xi] if is_number else xi if isinstance(xi, list) and xi else None
        if values is None or any(
            not isinstance(v, int | float) or isinstance(v, bool) for v in values
        ):
            msg = f"must be a number or a non-empty list of numbers, got {_short(xi)}"
            raise ValueError(msg)
        # Checked here, before the union: afterwards pydantic reports once per member.
        if not all(math.isfinite(v) for v in values):
            msg = f"must be finite, got {xi!r}"
            raise ValueError(msg)
        return xi

    @property
    def xis(self) -> list[float]:
        """The ξ values as a list (one entry for a single solve)."""
        return list(self.xi) if isinstance(self.xi, list) else [self.xi]


# --------------------------------------------------------------------------------------------
# Pipeline
# --------------------------------------------------------------------------------------------


class PipelineSpec(_Spec):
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
    grid: GridSpec = Field(
        description="How to discretise the state (and action).",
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
        description="What to solve.",
        examples=[{"xi": 1.0, "gamma": 0.975, "method": "full", "policy": "stochastic"}],
    )

    @model_validator(mode="after")
    def _check_grid_matches_log(self) -> Self:
        """Require one grid dimension per state key, and no other."""
        names = [d.name for d in self.grid.dims]
        unknown = [n for n in names if n not in self.log.state]
        uncovered = [s for s in self.log.state if s not in names]
        problems = []
        if unknown:
            problems.append(
                f"grid dimensions {unknown!r} are not state keys of the log {self.log.state!r}"
            )
        if uncovered:
            problems.append(f"state keys {uncovered!r} have no grid dimension")
        start = self.solve.start
        if isinstance(start, StatesStart) and len(start.states[0]) != len(self.log.state):
            problems.append(
                f"solve.start.states must have {len(self.log.state)} values each "
                f"(one per state key), got {len(start.states[0])}"
            )
        if problems:
            raise ValueError("; ".join(problems))
        return self


# --------------------------------------------------------------------------------------------
# Loading and error messages
# --------------------------------------------------------------------------------------------


def load_spec(path: str | Path) -> PipelineSpec:
    """Read and validate a pipeline specification from a JSON or YAML file.

    Files ending in ``.json`` are parsed as JSON; anything else as YAML (a superset of JSON).

    Args:
        path: The file.

    Returns:
        The validated specification.

    Raises:
        SpecError: The file cannot be read or parsed, or the specification is invalid; the
            message lists every problem with its location.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        msg = f"Cannot read the specification {str(path)!r}: {err}"
        raise SpecError(msg, file=str(path)) from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else yaml.safe_load(text)
    except json.JSONDecodeError as err:
        msg = (
            f"Cannot parse {str(path)!r} as JSON: {err.msg} at line {err.lineno}, "
            f"column {err.colno}"
        )
        raise SpecError(msg, file=str(path)) from None
    except yaml.YAMLError as err:
        msg = f"Cannot parse {str(path)!r} as YAML: {err}"
        raise SpecError(msg, file=str(path)) from None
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
            f"got {_short(data)}"
        )
        raise SpecError(msg, source=source)
    try:
        return PipelineSpec.model_validate(data)
    except ValidationError as err:
        problems = format_validation_error(err, PipelineSpec)
        msg = f"Invalid {source}:\n" + "\n".join(f"  {p}" for p in problems)
        raise SpecError(msg, source=source, problems=problems) from None


def format_validation_error(err: ValidationError, model: type[BaseModel]) -> list[str]:
    """Flatten a pydantic error into lines ``location: what was expected, got what was found``.

    Args:
        err: The error from validating ``model``.
        model: The model that was validated; its fields are walked to drop the discriminator
            tags that pydantic puts into error locations and to list the allowed keys when an
            unknown key is found.

    Returns:
        One line per problem, in pydantic's order, e.g. ``grid.dims[1].bins: must be ≥ 1, got 0``.
    """
    lines = []
    for e in err.errors(include_url=False):
        location, parent, node = _walk(model, e["loc"])
        lines.append(f"{location or '(top level)'}: {_describe(e, parent, node)}")
    return lines


def _walk(model: type[BaseModel], loc: tuple[int | str, ...]) -> tuple[str, Any, Any]:
    """Render ``loc`` as ``a.b[1].c`` and return the types of its parent and of itself.

    Discriminated-union members appear in pydantic locations as their tag (``dims.1.uniform``);
    they are skipped here because the user never wrote them.
    """
    text = ""
    node: Any = model
    parent: Any = model
    for part in loc:
        node = _unwrap(node)
        members = _union_members(node)
        if members is not None and isinstance(part, str):
            tagged = [m for m in members if _tag_of(m) == part]
            if tagged:
                node = tagged[0]
                continue
        parent = node
        if isinstance(part, int):
            text += f"[{part}]"
            args = typing.get_args(node)
            node = args[0] if args else Any
        else:
            text += f".{part}" if text else part
            fields = getattr(node, "model_fields", {})
            node = fields[part].annotation if part in fields else Any
    return text, _unwrap(parent), _unwrap(node)


def _unwrap(tp: Any) -> Any:
    """Strip ``Annotated`` and ``| None`` from a type."""
    while typing.get_origin(tp) is Annotated:
        tp = typing.get_args(tp)[0]
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return _unwrap(args[0])
    return tp


def _union_members(tp: Any) -> tuple[Any, ...] | None:
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        return typing.get_args(tp)
    return None


def _tag_of(tp: Any) -> str | None:
    fields = getattr(tp, "model_fields", {})
    kind = fields.get("kind")
    if kind is None:
        return None
    args = typing.get_args(kind.annotation)
    return str(args[0]) if args else None


_SIMPLE = {
    "missing": "is required",
    "float_type": "must be a number",
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_parsing": "must be an integer",
    "int_from_float": "must be an integer",
    "string_type": "must be a string",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "list_type": "must be a list",
    "model_type": "must be a mapping",
    "model_attributes_type": "must be a mapping",
    "dict_type": "must be a mapping",
    "finite_number": "must be a finite number",
}


def _describe(e: Any, parent: Any, node: Any) -> str:
    kind = e["type"]
    ctx = e.get("ctx", {})
    got = f", got {_short(e.get('input'))}"
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        allowed = sorted(getattr(parent, "model_fields", {}))
        return f"unknown key; allowed keys: {', '.join(allowed)}" if allowed else "unknown key"
    if kind in _SIMPLE:
        return _SIMPLE[kind] + got
    bounds = {"greater_than_equal": "≥", "greater_than": ">", "less_than": "<"}
    bounds["less_than_equal"] = "≤"
    if kind in bounds:
        limit = next(iter(ctx.values()))
        return f"must be {bounds[kind]} {limit}{got}"
    if kind == "too_short":
        n = ctx["min_length"]
        return f"must have at least {n} item{'s' if n != 1 else ''}{got}"
    if kind == "string_too_short":
        return f"must have at least {ctx['min_length']} character(s){got}"
    if kind == "string_too_long":
        return f"must have at most {ctx['max_length']} character(s){got}"
    if kind == "literal_error":
        return f"must be {ctx['expected']}{got}"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        tags = ", ".join(repr(_tag_of(m)) for m in _union_members(node) or ())
        found = f"got {ctx['tag']!r}" if kind == "union_tag_invalid" else "got none"
        return f"kind must be one of {tags}, {found}"
    if kind == "value_error":
        return str(ctx.get("error", e["msg"]))
    message = str(e["msg"])
    return message[:1].lower() + message[1:] + got


def _short(value: Any, limit: int = 80) -> str:
    """``repr`` of a found value, cut to ``limit`` characters so messages stay readable."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
