"""Sparse sufficient statistics of a transition log: n(s, a, s'), reward sums, squares.

The counts are the only thing the estimators read. They are built in one vectorised pass per
chunk of the log and chunks add up (``a + b``), which is also the unit of work that a
distributed engine parallelises.

Layout: a CSR-like structure over rows ``s * n_actions + a`` (shape ``(S*A,)``) and successor
columns ``0 .. S``, where column ``S`` is the absorbing terminal state that a ``terminated``
transition goes to. ``count``, ``reward_sum`` and ``reward_m2`` share one sparsity pattern.

Rewards are kept as sums and sums of squared deviations from each entry's mean (merged with
Chan's formula), not as raw sums of squares: a plant reward of 1000 ± 0.001 would lose its
spread to cancellation in ``Σr² − (Σr)²/n``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.errors import EstimationError

__all__ = ["TransitionCounts"]


@dataclass(frozen=True, eq=False)
class TransitionCounts:
    """Counts of observed transitions with reward sums, as a row-compressed sparse table.

    Attributes:
        n_states: Number of grid cells S (the terminal state is extra, at index S).
        n_actions: Number of actions A.
        indptr: Shape ``(S*A + 1,)``; entries of row ``s*A + a`` are ``indptr[r]:indptr[r+1]``.
        indices: Shape ``(nnz,)``; successor of each entry, in ``[0, S]`` and sorted per row.
        count: Shape ``(nnz,)``; number of observed transitions (float, integral values).
        reward_sum: Shape ``(nnz,)``; sum of the rewards of those transitions.
        reward_m2: Shape ``(nnz,)``; sum of squared deviations of those rewards from their mean.
    """

    n_states: int
    n_actions: int
    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    count: NDArray[np.float64]
    reward_sum: NDArray[np.float64]
    reward_m2: NDArray[np.float64]

    @property
    def terminal(self) -> int:
        """Index of the absorbing terminal state in the successor axis."""
        return self.n_states

    @property
    def n_pairs(self) -> int:
        """Number of state-action rows, ``S * A``."""
        return self.n_states * self.n_actions

    @property
    def nnz(self) -> int:
        """Number of distinct observed (s, a, s') triples."""
        return int(self.indices.size)

    @property
    def n_transitions(self) -> int:
        """Total number of observed transitions."""
        return int(self.count.sum())

    @property
    def has_terminal(self) -> bool:
        """Whether any transition went to the terminal state."""
        return bool(np.any(self.indices == self.terminal))

    def rows(self) -> NDArray[np.int64]:
        """Row index ``s*A + a`` of every entry, shape ``(nnz,)`` (read-only)."""
        return self._rows

    def pair_counts(self) -> NDArray[np.float64]:
        """Observations per state-action pair, shape ``(S*A,)`` (read-only)."""
        return self._pair_counts

    # Computed once: one fit reads each of them several times (the estimators, the layout
    # of the operators, the support rule); see bench/README.md, "Solver tuning".
    @cached_property
    def _rows(self) -> NDArray[np.int64]:
        rows = np.repeat(np.arange(self.n_pairs, dtype=np.int64), np.diff(self.indptr))
        rows.flags.writeable = False
        return rows

    @cached_property
    def _pair_counts(self) -> NDArray[np.float64]:
        weights = np.bincount(self._rows, weights=self.count, minlength=self.n_pairs)
        counts: NDArray[np.float64] = weights.astype(np.float64)
        counts.flags.writeable = False
        return counts

    @classmethod
    def empty(cls, n_states: int, n_actions: int) -> TransitionCounts:
        """Counts with no observation."""
        _check_sizes(n_states, n_actions)
        z = np.zeros(0)
        return cls(
            n_states,
            n_actions,
            np.zeros(n_states * n_actions + 1, dtype=np.int64),
            np.zeros(0, dtype=np.int64),
            z,
            z.copy(),
            z.copy(),
        )

    @classmethod
    def from_transitions(
        cls,
        state: ArrayLike,
        action: ArrayLike,
        next_state: ArrayLike,
        reward: ArrayLike,
        terminated: ArrayLike,
        *,
        n_states: int,
        n_actions: int,
    ) -> TransitionCounts:
        """Count transitions given as parallel arrays.

        Args:
            state: Cell index of each transition's state, in ``[0, n_states)``.
            action: Action index, in ``[0, n_actions)``.
            next_state: Cell index of the successor; ignored where ``terminated``.
            reward: Reward of each transition (finite).
            terminated: True where the successor is terminal (goes to the absorbing state).
            n_states: Number of grid cells S.
            n_actions: Number of actions A.

        Returns:
            The counts of these transitions.
        """
        _check_sizes(n_states, n_actions)
        s = np.asarray(state, dtype=np.int64)
        a = np.asarray(action, dtype=np.int64)
        term = np.asarray(terminated, dtype=bool)
        r = np.asarray(reward, dtype=np.float64)
        ns = np.where(term, n_states, np.asarray(next_state, dtype=np.int64))
        if not (s.shape == a.shape == ns.shape == r.shape == term.shape) or s.ndim != 1:
            msg = (
                "state, action, next_state, reward and terminated must be 1-d arrays of one "
                f"length, got shapes {s.shape}, {a.shape}, {ns.shape}, {r.shape}, {term.shape}"
            )
            raise ValueError(msg)
        _check_range("state", s, n_states)
        _check_range("action", a, n_actions)
        _check_range("next_state", ns, n_states + 1)
        if not np.all(np.isfinite(r)):
            msg = "reward must be finite"
            raise ValueError(msg)
        return cls._reduce(
            n_states, n_actions, s * n_actions + a, ns, np.ones_like(r), r, np.zeros_like(r)
        )

    def __add__(self, other: TransitionCounts) -> TransitionCounts:
        if (self.n_states, self.n_actions) != (other.n_states, other.n_actions):
            msg = (
                "cannot add counts of different sizes, "
                f"(S, A)=({self.n_states}, {self.n_actions}) and "
                f"({other.n_states}, {other.n_actions})"
            )
            raise ValueError(msg)
        return self._reduce(
            self.n_states,
            self.n_actions,
            np.concatenate([self.rows(), other.rows()]),
            np.concatenate([self.indices, other.indices]),
            np.concatenate([self.count, other.count]),
            np.concatenate([self.reward_sum, other.reward_sum]),
            np.concatenate([self.reward_m2, other.reward_m2]),
        )

    def require_data(self) -> None:
        """Raise :class:`EstimationError` when there is no transition at all."""
        if self.nnz == 0:
            msg = "the log holds no transition to estimate from (every row was dropped or empty)"
            raise EstimationError(msg)

    @classmethod
    def _reduce(
        cls,
        n_states: int,
        n_actions: int,
        row: NDArray[np.int64],
        col: NDArray[np.int64],
        count: NDArray[np.float64],
        rsum: NDArray[np.float64],
        m2: NDArray[np.float64],
    ) -> TransitionCounts:
        n_pairs = n_states * n_actions
        key = row * (n_states + 1) + col
        uniq, inverse = np.unique(key, return_inverse=True)
        n = uniq.size
        out_row = uniq // (n_states + 1)
        indptr = np.zeros(n_pairs + 1, dtype=np.int64)
        np.cumsum(np.bincount(out_row, minlength=n_pairs), out=indptr[1:])
        total = np.bincount(inverse, weights=count, minlength=n)
        total_sum = np.bincount(inverse, weights=rsum, minlength=n)
        # Chan et al.'s merge: M2 = Σ M2_i + Σ n_i (mean_i − mean)², every part positive.
        deviation = rsum / count - (total_sum / total)[inverse]
        total_m2 = np.bincount(inverse, weights=m2 + count * deviation * deviation, minlength=n)
        return cls(
            n_states,
            n_actions,
            indptr,
            (uniq % (n_states + 1)).astype(np.int64),
            total.astype(np.float64),
            total_sum.astype(np.float64),
            total_m2.astype(np.float64),
        )


def _check_sizes(n_states: int, n_actions: int) -> None:
    if n_states < 1 or n_actions < 1:
        msg = f"n_states and n_actions must be at least 1, got {n_states} and {n_actions}"
        raise ValueError(msg)


def _check_range(name: str, x: NDArray[np.int64], upper: int) -> None:
    if x.size and (x.min() < 0 or x.max() >= upper):
        msg = f"{name} must lie in [0, {upper}), found values in [{x.min()}, {x.max()}]"
        raise ValueError(msg)
