"""Fitting: from sparse transition counts to an :class:`~core.estimate.Estimate`.

:func:`fit` combines a transition model (:mod:`core.estimate.transitions`) and a reward model
(:mod:`core.estimate.rewards`); it asks each for its part and lays the result out as operators.
Everything is computed from the sparse counts in O(nnz + S·A) time and memory. A Dirichlet
prior α > 0 gives every successor in the support the background mass ``w = α / Z``, so each
operator is stored as ``sparse + outer(row_weight, col_support)``: the rank-one part holds the
value of an *unobserved* successor, the sparse part the correction at the observed ones.

Rows are state-action pairs ``r = s * A + a``; successor columns are ``0 .. S`` with ``S`` the
absorbing terminal state (see :mod:`core.counts`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.counts import TransitionCounts
from core.estimate.operators import Estimate, SparseRankOne
from core.estimate.rewards import RewardModel, RewardPosterior
from core.estimate.transitions import TransitionModel

__all__ = ["check_models", "fit", "reward_posterior", "successor_support"]


def _names(base: type[TransitionModel] | type[RewardModel]) -> str:
    """SigmaQ's own estimator classes deriving from ``base``, as "A, B or C".

    Subclasses defined outside ``core`` are accepted but not named, so the message does not
    depend on what else the process has imported.
    """
    names = [sub.__name__ for sub in base.__subclasses__() if sub.__module__.startswith("core.")]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def check_models(transitions: object, rewards: object) -> None:
    """Raise :class:`TypeError` unless the models are a transition and a reward estimator."""
    if not isinstance(transitions, TransitionModel):
        msg = f"transitions must be {_names(TransitionModel)}, got {transitions!r}"
        raise TypeError(msg)
    _check_reward_model(rewards)


def _check_reward_model(rewards: object) -> None:
    if not isinstance(rewards, RewardModel):
        msg = f"rewards must be {_names(RewardModel)}, got {rewards!r}"
        raise TypeError(msg)


def reward_posterior(counts: TransitionCounts, rewards: RewardModel) -> RewardPosterior:
    """The reward model's posterior (:meth:`RewardModel.posterior`), after checking its type.

    Raises:
        TypeError: ``rewards`` is not a :class:`RewardModel`.
    """
    _check_reward_model(rewards)
    return rewards.posterior(counts)


def successor_support(counts: TransitionCounts) -> NDArray[np.float64]:
    """The successors that a Dirichlet prior gives mass to, 0/1 of shape ``(S+1,)``.

    Decision: the S grid cells always, the terminal state S only if some transition in the
    counts terminated. A log that never terminates gives no evidence that ending is possible,
    and prior mass on the zero-value terminal state would bias every value towards 0.
    """
    support = np.ones(counts.n_states + 1)
    support[counts.terminal] = 1.0 if counts.has_terminal else 0.0
    return support


@dataclass(frozen=True, eq=False)
class _Layout:
    """CSR layout of the operators' sparse parts: the kept observed entries plus self-loops.

    Rows of self-loop pairs lose their observed entries (frequentist N = 1) and get one entry
    at their own cell; every other row keeps its observed entries in the counts' order. Built
    in O(nnz + S·A) without sorting.
    """

    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    kept: NDArray[np.bool_]
    kept_pos: NDArray[np.int64]
    loop_pos: NDArray[np.int64]

    @classmethod
    def build(cls, counts: TransitionCounts, loop: NDArray[np.bool_]) -> _Layout:
        if not loop.any():
            # No self-loop row (always so under a Dirichlet prior with α > 0): the counts'
            # own layout, shared.
            every = np.arange(counts.nnz, dtype=np.int64)
            kept_all = np.ones(counts.nnz, dtype=bool)
            return cls(counts.indptr, counts.indices, kept_all, every, np.zeros(0, np.int64))
        rows = counts.rows()
        kept = ~loop[rows]
        row_len = np.diff(counts.indptr)
        new_len = np.where(loop, 1, row_len)
        indptr = np.zeros(counts.n_pairs + 1, dtype=np.int64)
        np.cumsum(new_len, out=indptr[1:])
        kept_rows = rows[kept]
        offset = np.flatnonzero(kept) - counts.indptr[kept_rows]
        kept_pos = indptr[kept_rows] + offset
        loop_rows = np.flatnonzero(loop).astype(np.int64)
        loop_pos = indptr[loop_rows]
        indices = np.empty(int(indptr[-1]), dtype=np.int64)
        indices[kept_pos] = counts.indices[kept]
        indices[loop_pos] = loop_rows // counts.n_actions
        return cls(indptr, indices, kept, kept_pos, loop_pos)

    def operator(
        self,
        kept_values: NDArray[np.float64],
        loop_value: float,
        row_weight: NDArray[np.float64],
        col_support: NDArray[np.float64],
    ) -> SparseRankOne:
        """The operator with ``kept_values`` at kept entries and ``loop_value`` at loops.

        The layout is canonical CSR: the counts' columns are sorted and unique per row, and
        a self-loop row has its one entry.
        """
        data = np.empty(self.indices.size)
        data[self.kept_pos] = kept_values
        data[self.loop_pos] = loop_value
        return SparseRankOne(data, self.indices, self.indptr, row_weight, col_support)


def fit(counts: TransitionCounts, transitions: TransitionModel, rewards: RewardModel) -> Estimate:
    """Fit P(s'|s, a) and R(s, a, s') with their uncertainties from sparse counts.

    Rewards are modelled per (s, a, s') always: per-(s, a) rewards cannot reproduce the
    paper's Table 1 (docs/decisions.md#d13). Time and memory are O(nnz + S·A); no dense
    ``(S*A, S+1)`` array is built.

    Args:
        counts: Transition counts with at least one transition.
        transitions: The transition model.
        rewards: The reward model.

    Returns:
        The estimate; its rows of P sum to 1, ``cov_scale`` and ``p2_var_r`` are ≥ 0 and no
        field is NaN. ``supported`` marks pairs with enough data (see
        :meth:`TransitionModel.supported`), ``visits`` holds N(s, a).

    Raises:
        EstimationError: The counts hold no transition.
        TypeError: A model is not a :class:`TransitionModel` / :class:`RewardModel`.
    """
    check_models(transitions, rewards)
    counts.require_data()
    support = successor_support(counts)
    n_support = float(support.sum())
    rw = rewards.posterior(counts)
    row = transitions.rows(counts, n_support)
    layout = _Layout.build(counts, row.loop)

    entry_rows = counts.rows()[layout.kept]
    w = row.weight[entry_rows]
    p = counts.count[layout.kept] / row.z[entry_rows] + w
    r = rw.mean[layout.kept]
    v = rw.var[layout.kept]
    r_bg, v_bg = rw.background_mean, rw.background_var

    # Rank-one part: the value at an unobserved successor (w, w·r_bg, w², w²·r_bg); sparse
    # part: the full value at an observed successor minus that background; self-loops: 1, r_bg.
    w2 = row.weight**2
    p_op = layout.operator(p - w, 1.0, row.weight.copy(), support)
    pr_op = layout.operator(p * r - w * r_bg, r_bg, row.weight * r_bg, support)
    p2_op = layout.operator(p * p - w * w, 1.0, w2, support)
    p2r_op = layout.operator(p * p * r - w * w * r_bg, r_bg, w2 * r_bg, support)

    # Unobserved successors in each row's support: K minus the observed ones (every observed
    # successor lies in the support; the terminal state only when some transition ended).
    n_obs = np.bincount(entry_rows, minlength=counts.n_pairs).astype(np.float64)
    unobserved = n_support - n_obs

    def reduce(
        entry: NDArray[np.float64], background: NDArray[np.float64], loop: float
    ) -> NDArray[np.float64]:
        out = np.bincount(entry_rows, weights=entry, minlength=counts.n_pairs) + background
        out[row.loop] = loop
        return out

    return Estimate(
        n_states=counts.n_states,
        n_actions=counts.n_actions,
        P=p_op,
        PR=pr_op,
        P2=p2_op,
        P2R=p2r_op,
        r_mean=reduce(p * r, unobserved * row.weight * r_bg, r_bg),
        r2_mean=reduce(p * r * r, unobserved * row.weight * r_bg**2, r_bg**2),
        p2r2=reduce(p * p * r * r, unobserved * w2 * r_bg**2, r_bg**2),
        p2_var_r=reduce(p * p * v, unobserved * w2 * v_bg, v_bg),
        cov_scale=row.cov_scale,
        visits=counts.pair_counts(),
        supported=transitions.supported(counts),
        description=f"{transitions.description}, {rewards.description}",
    )
