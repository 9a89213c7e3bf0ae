"""Request and answer of ``POST /v1/policies/{id}/act``: states in, suggestions out.

Kept apart from :mod:`service.schemas` (the resources' schemas): this is the online
path a plant calls every control step, parsed by :mod:`service.act_fast_path` too.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from service.schemas import Schema

__all__ = ["ActRequest", "ActResult", "ActionsPublic"]


class ActRequest(Schema):
    """One state vector or several; each has one value per state key of the log spec."""

    state: list[float] | None = Field(
        default=None, description="One state vector.", examples=[[110.0, 0.2]]
    )
    states: list[list[float]] | None = Field(
        default=None,
        description="Several state vectors.",
        examples=[[[110.0, 0.2], [95.0, 0.4]]],
    )
    xi: float | None = Field(
        default=None,
        description="Which ξ of a sweep to use; required when the policy holds several.",
        examples=[None],
    )
    fallback: Literal["operators", "refuse"] = Field(
        default="operators",
        description=(
            "In a cell without data: 'operators' answers the operators' distribution "
            "estimated from the log (deferred: true); 'refuse' answers 422."
        ),
        examples=["operators"],
    )

    @model_validator(mode="after")
    def _exactly_one(self) -> ActRequest:
        if (self.state is None) == (self.states is None):
            msg = "give exactly one of 'state' (one vector) or 'states' (a list of vectors)"
            raise ValueError(msg)
        if self.states is not None and not self.states:
            msg = "'states' must hold at least one state vector"
            raise ValueError(msg)
        return self

    def vectors(self) -> list[list[float]]:
        """The state vectors as a list (one entry for ``state``)."""
        return [self.state] if self.state is not None else list(self.states or [])


class ActResult(Schema):
    """What the policy suggests in one state."""

    state: list[float] = Field(description="The state vector as given.", examples=[[110.0, 0.2]])
    cell: int = Field(description="Grid cell of the state (row-major id).", examples=[14])
    index: list[int] = Field(description="Bin index per dimension.", examples=[[2, 2]])
    clipped: bool = Field(
        description="Whether a value lay outside the grid (clipped to the border).",
        examples=[False],
    )
    visits: int = Field(description="Logged transitions from the cell.", examples=[37])
    supported: bool = Field(
        description="Whether the log has data in the cell (visits > 0).", examples=[True]
    )
    deferred: bool = Field(
        description=(
            "Whether the policy leaves the cell to the operators: probs are their "
            "distribution estimated from the log."
        ),
        examples=[False],
    )
    probs: list[float] = Field(description="π(a|cell) per action index.", examples=[[0.0, 1.0]])
    action: int = Field(
        description="The suggested action index (highest π, lowest index on ties).",
        examples=[1],
    )
    action_value: float = Field(
        description="The suggested action's logged code (or bin centre).", examples=[1.0]
    )
    q: list[float] = Field(description="Q(cell, a) per action.", examples=[[41.2, 43.0]])
    sigma_q: list[float] = Field(description="σQ(cell, a) per action.", examples=[[2.1, 1.9]])
    q_u: list[float] = Field(
        description="Q − ξσQ per action (the guaranteed performance).", examples=[[39.1, 41.1]]
    )


class ActionsPublic(Schema):
    """The policy's suggestion for each state, in request order."""

    data: list[ActResult] = Field(description="One entry per state.")
    count: int = Field(description="Number of states.", examples=[1])
