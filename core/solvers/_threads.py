"""Solves run with one BLAS thread.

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
settings after it; its controller, which finds the loaded libraries, is created once.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from threadpoolctl import ThreadpoolController

__all__ = ["one_blas_thread"]

_P = ParamSpec("_P")
_R = TypeVar("_R")


@functools.cache
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


def one_blas_thread(func: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run ``func`` with every loaded BLAS library limited to one thread."""

    @functools.wraps(func)
    def limited(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with _controller().limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return limited
