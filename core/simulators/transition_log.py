"""A tabular benchmark through the product path: its log as a plant's CSV, and back.

A discrete benchmark enters the pipeline the way a plant's log does: a transition table
(:func:`transition_log`; layout ``"transitions"``, one row per logged step with its successor,
episode id and terminated/truncated flags) read with :func:`transition_log_spec`, whose grid is
one discrete dimension ``s`` holding every state id, so that cell ``i`` is state ``i``
(docs/decisions.md, "Benchmarks through the pipeline"). The report's recommendation then maps
back to a policy on the true MDP with :func:`deployed_policy`: deferred cells are run by the
operators, i.e. by the TRUE behaviour policy, as ``act`` answers them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from core.improvement import Batch
from core.report import Report, Solution
from core.spec import PipelineSpec

__all__ = ["deployed_policy", "transition_log", "transition_log_spec"]

# The CSV columns :func:`transition_log` writes and :func:`transition_log_spec` reads.
_COLUMNS = ("episode", "step", "s", "a", "r", "s_next", "terminated", "truncated")


def transition_log(batch: Batch) -> pd.DataFrame:
    """The batch as a plant's transition log, one row per step, in log order.

    The last step of an episode that did not terminate is flagged ``truncated`` (a time limit,
    or the end of a continuing trajectory).

    Args:
        batch: Logged steps, episodes contiguous (as :func:`~core.simulators.sample_batch`
            returns them).

    Returns:
        Columns ``episode, step, s, a, r, s_next, terminated, truncated``; ``step`` counts
        from 0 within each episode.
    """
    episode = np.asarray(batch.episode)
    n = episode.size
    first = np.ones(n, dtype=bool)
    first[1:] = episode[1:] != episode[:-1]
    last = np.ones(n, dtype=bool)
    last[:-1] = first[1:]
    start_index = np.maximum.accumulate(np.where(first, np.arange(n), 0))
    terminated = np.asarray(batch.terminated, dtype=bool)
    values: list[Any] = [
        episode,
        np.arange(n) - start_index,
        batch.state,
        batch.action,
        batch.reward,
        batch.next_state,
        terminated,
        last & ~terminated,
    ]
    return pd.DataFrame(dict(zip(_COLUMNS, values, strict=True)))


def transition_log_spec(n_states: int, solve: dict[str, Any]) -> PipelineSpec:
    """The pipeline spec that reads a :func:`transition_log` CSV onto a grid of all states.

    Args:
        n_states: Number of states S of the benchmark; the grid's dimension ``s`` has the
            values ``0 … S−1`` (cell ``i`` is state ``i``, visited or not).
        solve: The solve section (e.g. ``{"xi": [1, 2], "gamma": 0.95}``); everything it
            leaves out takes the product's default (objective ``"improvement"``, SigmaQ's
            method, held-out validation, start = the episodes' first states).

    Returns:
        The validated spec.
    """
    return PipelineSpec.model_validate(
        {
            "log": {
                "format": "csv",
                "layout": "transitions",
                "state": ["s"],
                "next_state": ["s_next"],
                "action": "a",
                "reward": "r",
                "episode": "episode",
                "time": "step",
                "terminated": "terminated",
                "truncated": "truncated",
            },
            "grid": {"dims": [{"name": "s", "kind": "discrete", "values": list(range(n_states))}]},
            "solve": solve,
        }
    )


def deployed_policy(
    report: Report, solution: Solution, behaviour: ArrayLike
) -> NDArray[np.float64]:
    """What runs on the true MDP once ``solution`` is deployed: π in its cells, π_b where deferred.

    Args:
        report: The report (its ``actions`` map the report's action indices to logged codes).
        solution: One of its solutions, on a :func:`transition_log_spec` grid.
        behaviour: The TRUE behaviour policy, shape ``(S, A)``; the operators act with it in
            deferred cells.

    Returns:
        ``π(a|s)``, shape ``(S, A)``; actions the log never shows get probability 0.

    Raises:
        ValueError: The solution's cells or actions do not fit ``behaviour``'s shape.
    """
    pi_b = np.asarray(behaviour, dtype=np.float64)
    codes = [round(a.value) for a in report.actions]
    if len(solution.cells) != pi_b.shape[0] or not all(0 <= c < pi_b.shape[1] for c in codes):
        msg = (
            f"the solution has {len(solution.cells)} cells and actions {codes!r}, "
            f"the behaviour shape {pi_b.shape!r}"
        )
        raise ValueError(msg)
    out = pi_b.copy()
    for cell in solution.cells:
        if not cell.deferred:
            out[cell.cell] = 0.0
            out[cell.cell, codes] = cell.probs
    return out
