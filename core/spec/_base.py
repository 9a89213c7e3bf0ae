"""The base of every specification model."""

from __future__ import annotations

from pydantic import (
    BaseModel,
    ConfigDict,
)

__all__ = ["SpecModel"]


class SpecModel(BaseModel):
    """Base of every specification model: unknown keys and non-finite numbers are errors."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
