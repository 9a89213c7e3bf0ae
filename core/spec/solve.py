"""The solve: ξ, γ, the method, the policy kind and the start-state distribution."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated, Any, Literal, Self

from pydantic import (
    Field,
    field_validator,
    model_validator,
)

from core.spec._base import SpecModel
from core.spec.error_text import shorten
from core.spec.improvement import ImprovementSpec, Objective

__all__ = [
    "DEFAULT_GAMMA",
    "DEFAULT_XI",
    "EpisodesStart",
    "SolveSpec",
    "StartSpec",
    "StatesStart",
    "UniformStart",
]

DEFAULT_XI = (0.0, 1.0, 2.0)
"""ξ when the spec gives none: a sweep from the expected improvement (ξ = 0) to guarantees at
Φ(1) ≈ 84 % and Φ(2) ≈ 98 %, so that the report shows what each level of confidence costs and
nobody has to choose a confidence before seeing the trade-off."""

DEFAULT_GAMMA = 0.99
"""γ when the spec gives none: an effective horizon 1/(1 − γ) of 100 steps, long enough for the
slow dynamics of a process plant and short enough that values stay well conditioned."""


class EpisodesStart(SpecModel):
    """Start-state distribution: the empirical distribution of the episodes' first states."""

    kind: Literal["episodes"] = Field(description="Start kind.", examples=["episodes"])


class UniformStart(SpecModel):
    """Start-state distribution: uniform over the cells that the log visits."""

    kind: Literal["uniform"] = Field(description="Start kind.", examples=["uniform"])


class StatesStart(SpecModel):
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

    def width_problem(self, state_keys: Sequence[str], *, location: str) -> str | None:
        """Why the states do not fit a log with ``state_keys``, or None when they do.

        Args:
            state_keys: The log's state keys (one value per key in every state).
            location: Where this start sits, prefixed to the message (``"solve.start"``).
        """
        width = len(self.states[0])
        if width == len(state_keys):
            return None
        return (
            f"{location}.states must have {len(state_keys)} values each (one per state key "
            f"{list(state_keys)!r}), got {width}"
        )


StartSpec = Annotated[EpisodesStart | UniformStart | StatesStart, Field(discriminator="kind")]


class SolveSpec(SpecModel):
    """The solve: what to optimise, confidence ξ, discount γ, method and stopping rule."""

    xi: float | list[float] = Field(
        default=list(DEFAULT_XI),
        description=(
            "Confidence parameter ξ: the guaranteed improvement E[ΔV] − ξ·σ(ΔV) holds with "
            "probability Φ(ξ) (objective 'improvement'), or ξ of Q − ξσQ (objective "
            "'certain-optimal'; ξ = 0: expectation-optimal, ξ < 0: optimistic); a list is a "
            "sweep, one policy per value. Default the sweep [0, 1, 2]: the expected improvement "
            "and guarantees at 84 % and 98 %."
        ),
        examples=[1.0, [0.0, 1.0, 2.0]],
    )
    gamma: float = Field(
        default=DEFAULT_GAMMA,
        gt=0.0,
        lt=1.0,
        description="Discount factor, in (0, 1); default 0.99 (an effective horizon of 100 steps).",
        examples=[0.99],
    )
    objective: Objective = Field(
        default="improvement",
        description=(
            "'improvement': a policy better than today's operation (estimated from the log) "
            "with a guarantee, see 'improvement'; 'certain-optimal': the paper's policy "
            "maximising Q − ξσQ ('method', 'policy', 'tolerance', 'max_iterations')."
        ),
        examples=["improvement"],
    )
    improvement: ImprovementSpec = Field(
        default_factory=ImprovementSpec,
        description="The improvement method and its parameters (objective 'improvement').",
        examples=[{"method": "sigmaq"}],
    )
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
            msg = f"must be a number or a non-empty list of numbers, got {shorten(xi)}"
            raise ValueError(msg)
        # Checked here, before the union: afterwards pydantic reports once per member.
        if not all(math.isfinite(v) for v in values):
            msg = f"must be finite, got {xi!r}"
            raise ValueError(msg)
        return xi

    @model_validator(mode="after")
    def _check_improvement_xi(self) -> Self:
        """An improvement guarantee needs ξ ≥ 0 (a negative ξ would guarantee nothing)."""
        if self.objective == "improvement" and any(x < 0 for x in self.xis):
            msg = f"xi must be ≥ 0 with objective 'improvement', got {self.xi!r}"
            raise ValueError(msg)
        return self

    @property
    def xis(self) -> list[float]:
        """The ξ values as a list (one entry for a single solve)."""
        return list(self.xi) if isinstance(self.xi, list) else [self.xi]
