"""SigmaQ's method in the benchmarks' registry (``bench/spi.py`` merges every ``*_METHODS``)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from core.improvement._batch import Batch, Improvement
from core.improvement._guaranteed import (
    DEFAULT_ALPHA,
    DEFAULT_BOOTSTRAP,
    DEFAULT_CHOICE,
    DEFAULT_CORRECTION,
    DEFAULT_PESSIMISM,
    DEFAULT_SPREAD,
    guaranteed_improvement,
)

__all__ = ["SIGMAQ_METHODS"]


def _registered(xi: float) -> Callable[..., Improvement]:
    def method(
        batch: Batch,
        *,
        gamma: float,
        behaviour: NDArray[np.float64] | None = None,
        start: NDArray[np.float64] | None = None,
        **params: float,
    ) -> Improvement:
        return guaranteed_improvement(
            batch,
            gamma=gamma,
            xi=xi,
            behaviour=behaviour,
            start=start,
            alpha=float(params.get("alpha", DEFAULT_ALPHA)),
            pessimism=float(params.get("pessimism", DEFAULT_PESSIMISM)),
            bootstrap=int(params.get("bootstrap", DEFAULT_BOOTSTRAP)),
            holdout=float(params.get("holdout", 0.0)),
            correction="max-t" if params.get("maxt", DEFAULT_CORRECTION == "max-t") else "union",
            spread=bool(params.get("spread", DEFAULT_SPREAD)),
            choose="bound" if params.get("bybound", DEFAULT_CHOICE == "bound") else "expected",
        )

    method.__doc__ = f"SigmaQ's guaranteed improvement at ξ = {xi:g} (registry entry)."
    return method


SIGMAQ_METHODS: dict[str, Callable[..., Improvement]] = {
    "sigmaq-xi1": _registered(1.0),
    "sigmaq-xi2": _registered(2.0),
}
"""SigmaQ's method for the benchmarks' registry, at ξ = 1 and 2 (other keyword arguments of
the harness, e.g. N∧ or κ of the reference methods, are ignored; ``alpha``, ``pessimism``,
``bootstrap`` and ``holdout`` are passed on; ``maxt=0``/``1`` selects the union-bound/max-t
correction, ``spread=0``/``1`` the bootstrap spread in σ and ``bybound=1`` deploys the best
bound instead of the largest expected gain, for comparisons on the same seeds)."""
