"""A ξ sweep's certain-optimal solves as independent tasks, and the hook an engine plugs into.

:func:`core.pipeline.solve_model` solves each ξ of a sweep on its own (no warm start from the
previous ξ), so the solves can run anywhere and in any order with the same results.
:func:`solve_xi` is that one solve; a :class:`SweepMap` runs it for every ξ. Core runs the
sweep itself, one ξ after the other, when no map is given; the service passes a Dask map
(``service/dask_sweep.py``) when it runs on a cluster. Core never imports an engine.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from core import solvers
from core.estimate import Estimate
from core.solvers import SolveResult
from core.spec import SolveSpec

__all__ = ["SweepMap", "run_here", "solve_xi"]

_T = TypeVar("_T")


class SweepMap(Protocol):
    """Runs ``fn(item, **shared)`` for every item, wherever it likes; results in item order.

    ``shared`` holds the large arguments common to every call (the estimate), which an engine
    may ship once instead of once per item. ``done(i, result)`` is called in the caller's
    thread as each item finishes (in any order), ``wait()`` now and then while none has; if
    either raises (how a cancelled job stops), the map abandons the items not yet done and
    re-raises. An error of ``fn`` propagates the same way.
    """

    def __call__(
        self,
        fn: Callable[..., _T],
        items: Sequence[float],
        shared: Mapping[str, Any],
        done: Callable[[int, _T], None],
        wait: Callable[[], None],
    ) -> list[_T]:
        """Run the calls; the results in the order of ``items``."""


def run_here(
    fn: Callable[..., _T],
    items: Sequence[float],
    shared: Mapping[str, Any],
    done: Callable[[int, _T], None],
    wait: Callable[[], None],
) -> list[_T]:
    """The :class:`SweepMap` of this process: the items one after the other, in order."""
    out: list[_T] = []
    for i, item in enumerate(items):
        out.append(fn(item, **shared))
        done(i, out[-1])
    return out


def solve_xi(
    xi: float,
    *,
    estimate: Estimate,
    solve: SolveSpec,
    start: NDArray[np.float64],
    callback: Callable[[int, float], None] | None = None,
) -> SolveResult:
    """The certain-optimal solve of ``estimate`` at one ξ, as the solve spec configures it.

    Args:
        xi: The uncertainty weight ξ.
        estimate: The model's estimate (S cells, A actions).
        solve: The solve spec (γ, method, policy, tolerance, iterations, evaluation).
        start: Shape ``(S,)``; the start distribution d0.
        callback: The solver's per-iteration callback ``(iteration, residual)``, if any.

    Returns:
        The solver's result.
    """
    return solvers.solve(
        estimate,
        xi=xi,
        gamma=solve.gamma,
        method=solve.method,
        policy=solve.policy,
        tol=solve.tolerance,
        max_iter=solve.max_iterations,
        start=start,
        report_evaluation=solve.evaluation,
        callback=callback,
    )
