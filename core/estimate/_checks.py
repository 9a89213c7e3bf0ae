"""Argument checks shared by the estimator dataclasses."""

from __future__ import annotations

import math

__all__ = ["require_at_least_zero", "require_finite", "require_positive"]


def require_finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        msg = f"{name} must be a finite number, got {value!r}"
        raise ValueError(msg)


def require_at_least_zero(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        msg = f"{name} must be a finite number ≥ 0, got {value!r}"
        raise ValueError(msg)


def require_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        msg = f"{name} must be a finite number > 0, got {value!r}"
        raise ValueError(msg)
