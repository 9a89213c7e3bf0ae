"""The improvement option of a solve: which method improves on today's operation, and how.

``solve.objective = "improvement"`` (the default) optimises against the operators' policy
estimated from the log; ``solve.improvement`` picks the method by its registry name (see
:data:`core.improvement_stage.METHODS`) and holds the parameters of every method. A method
ignores the parameters it does not take. The defaults are SigmaQ's own method with the
parameters core.improvement documents as measured (docs/decisions.md, "SigmaQ's guaranteed
improvement"): they meet issue 11's benchmark targets, α = 1 over all cells does not.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from core.improvement import DEFAULT_ALPHA, DEFAULT_BOOTSTRAP, DEFAULT_PESSIMISM
from core.spec._base import SpecModel

__all__ = ["ImprovementSpec", "MethodName", "Objective"]

MethodName = Literal[
    "sigmaq", "basic-rl", "pi-b-spibb", "pi-leq-b-spibb", "lower-spibb", "soft-spibb", "ramdp"
]
"""The registry names; ``lower-spibb`` is an alias of ``pi-leq-b-spibb``."""

Objective = Literal["improvement", "certain-optimal"]
"""What a solve optimises: improvement over today's operation, or the paper's Q − ξσQ."""


class ImprovementSpec(SpecModel):
    """How the policy improves on today's operation (``solve.objective = "improvement"``)."""

    method: MethodName = Field(
        default="sigmaq",
        description=(
            "'sigmaq': SigmaQ's guaranteed improvement (maximises E[ΔV] − ξ·σ(ΔV) with a "
            "selection correction); the reference methods of the safe-policy-improvement "
            "literature: 'basic-rl', 'pi-b-spibb' (N∧), 'pi-leq-b-spibb' alias "
            "'lower-spibb' (N∧), 'soft-spibb' (ε), 'ramdp' (κ). Reference methods make no "
            "claim of their own: the report gives their ΔV from the same model, uncorrected."
        ),
        examples=["sigmaq"],
    )
    alpha: float = Field(
        default=DEFAULT_ALPHA,
        ge=0.0,
        description="Dirichlet concentration per observed successor of the improvement model.",
        examples=[DEFAULT_ALPHA],
    )
    pessimism: float = Field(
        default=DEFAULT_PESSIMISM,
        ge=0.0,
        description="'sigmaq': β of the allowance for successors not yet seen, β/(N + β).",
        examples=[DEFAULT_PESSIMISM],
    )
    bootstrap: int = Field(
        default=DEFAULT_BOOTSTRAP,
        ge=0,
        le=100,
        description="'sigmaq': redrawn logs per candidate for the optimizer's-curse correction.",
        examples=[DEFAULT_BOOTSTRAP],
    )
    n_wedge: float = Field(
        default=20.0,
        ge=0.0,
        description="SPIBB: N∧, pairs seen fewer times keep the operators' probability.",
        examples=[20.0],
    )
    epsilon: float = Field(
        default=1.0, gt=0.0, description="Soft-SPIBB: the error budget ε.", examples=[1.0]
    )
    kappa: float = Field(
        default=0.1, ge=0.0, description="RaMDP: the count penalty κ.", examples=[0.1]
    )
    validation_every: int = Field(
        default=5,
        ge=2,
        le=100,
        description=(
            "Hold out one episode (or segment of a continuing log) in this many for the "
            "model-free check; the policy is chosen on the rest."
        ),
        examples=[5],
    )
    seed: int = Field(
        default=0, ge=0, description="Seed of the hold-out offset and bootstraps.", examples=[0]
    )

    def params(self) -> dict[str, float]:
        """The keyword parameters every registered method is called with."""
        return {
            "alpha": self.alpha,
            "pessimism": self.pessimism,
            "bootstrap": self.bootstrap,
            "n_wedge": self.n_wedge,
            "epsilon": self.epsilon,
            "kappa": self.kappa,
        }
