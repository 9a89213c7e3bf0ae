"""Solves beyond 64 states run with one BLAS thread.

numpy and scipy each ship their own OpenBLAS, and each starts a pool of busy-waiting threads
(one per core by default). A solve makes many BLAS calls of moderate size (Newton systems of
a few hundred unknowns, S × m products, S×S inverses), and on 2 cores the two pools take the
cores from each other: one thread per library made the plant grid's solves about twice as
fast, and only a lone large dense inverse gains from a second thread. One thread is also what
the service's parallel job workers need.

threadpoolctl sets the limit for the duration of the call and restores the libraries'
settings after it; its controller, which finds the loaded libraries, is created once. Setting
and restoring costs tens of µs, more than the threads cost on small problems, so solves of at
most ``_UNLIMITED_MAX_STATES`` states run as they are (RiverSwim is re-solved 5000 times in
the online loop). Figures: bench/README.md, "Solver tuning".
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

from core.estimate import Estimate

__all__ = ["one_blas_thread"]

_P = ParamSpec("_P")
_R = TypeVar("_R")

_UNLIMITED_MAX_STATES = 64


@functools.cache
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


def one_blas_thread(func: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run ``func(estimate, ...)`` with every loaded BLAS library limited to one thread.

    Problems of at most ``_UNLIMITED_MAX_STATES`` states run without the limit. The estimate
    is the first argument, given by position or as ``estimate=``.
    """

    @functools.wraps(func)
    def limited(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        estimate = args[0] if args else kwargs["estimate"]
        if isinstance(estimate, Estimate) and estimate.n_states <= _UNLIMITED_MAX_STATES:
            return func(*args, **kwargs)
        with _controller().limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return limited
