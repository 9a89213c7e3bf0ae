"""Solves beyond 64 states run with one BLAS thread.

numpy and scipy each ship their own OpenBLAS, and each starts a pool of busy-waiting threads
(one per core by default). A solve makes many BLAS calls of moderate size (Newton systems of
a few hundred unknowns, S × m products, S×S inverses), and on 2 cores the two pools take the
cores from each other. Measured on the 1296-cell plant grid of bench/plant_grid.py (ξ = 1,
stochastic): the full-matrix solve took 6.45–6.56 s with two threads per library and
3.16–3.42 s with one (3.71–3.98 s with one library limited); DUIPI 0.63 s against 0.42 s; two
full-matrix solves in parallel processes 14.7–15.1 s each against 3.1 s. Only a lone
large dense inverse gains from a second thread (one full evaluation of a 4096-cell grid:
2.7 s against 3.8 s), which does not make up for the rest. One thread is also what the
service's parallel job workers need.

threadpoolctl sets the limit for the duration of the call and restores the libraries'
settings after it; its controller, which finds the loaded libraries, is created once. Setting
and restoring costs 30–60 µs, and on small problems the threads cost nothing: a scratch
timing of deterministic solves of random MDPs (2 actions, both methods) found the solve
25–57 µs faster without the limit up to 64 states (of 0.3–2.3 ms), and 0.1–1.4 ms slower from
128 states on; two processes in parallel (stochastic full-matrix solves of 16–64 states) used
no more CPU time per solve without it. Solves of at most ``_UNLIMITED_MAX_STATES`` states
therefore run as they are (RiverSwim re-solved in the online loop of bench/table3.py, 5000
times).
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
