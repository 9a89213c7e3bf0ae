"""The batch of logged transitions an improvement method learns from, and what it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.counts import TransitionCounts

__all__ = ["Batch", "Improvement", "empirical_behaviour"]


def _frozen(x: ArrayLike, dtype: type) -> NDArray[Any]:
    out: NDArray[Any] = np.array(x, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Batch:
    """Logged transitions on a grid of ``n_states`` cells and ``n_actions`` actions.

    All arrays have shape ``(N,)`` and are in log order: the steps of an episode are
    consecutive and in time order, so that trajectory-based estimators (importance sampling)
    can read them. ``next_state`` is ignored where ``terminated``.

    Attributes:
        n_states: Number of cells S.
        n_actions: Number of actions A.
        state: Cell of each transition, in ``[0, S)``.
        action: Action index, in ``[0, A)``.
        reward: Reward (finite).
        next_state: Successor cell, in ``[0, S)``.
        terminated: Whether the successor is terminal (absorbing, value 0).
        episode: Episode id of each transition (non-decreasing within the log is not
            required, but each episode's transitions are contiguous).
    """

    n_states: int
    n_actions: int
    state: NDArray[np.int64]
    action: NDArray[np.int64]
    reward: NDArray[np.float64]
    next_state: NDArray[np.int64]
    terminated: NDArray[np.bool_]
    episode: NDArray[np.int64]

    @classmethod
    def from_arrays(
        cls,
        state: ArrayLike,
        action: ArrayLike,
        reward: ArrayLike,
        next_state: ArrayLike,
        terminated: ArrayLike | None = None,
        episode: ArrayLike | None = None,
        *,
        n_states: int,
        n_actions: int,
    ) -> Batch:
        """Build a batch from parallel arrays (``terminated`` default False, one episode)."""
        s = _frozen(state, np.int64)
        n = s.size
        term = np.zeros(n, dtype=bool) if terminated is None else terminated
        ep = np.zeros(n, dtype=np.int64) if episode is None else episode
        batch = cls(
            n_states=int(n_states),
            n_actions=int(n_actions),
            state=s,
            action=_frozen(action, np.int64),
            reward=_frozen(reward, np.float64),
            next_state=_frozen(next_state, np.int64),
            terminated=_frozen(term, np.bool_),
            episode=_frozen(ep, np.int64),
        )
        shapes = {
            name: getattr(batch, name).shape
            for name in ("state", "action", "reward", "next_state", "terminated", "episode")
        }
        if len(set(shapes.values())) != 1 or s.ndim != 1:
            msg = f"the batch's arrays must be 1-d of one length, got shapes {shapes}"
            raise ValueError(msg)
        return batch

    @property
    def n_transitions(self) -> int:
        """Number of transitions N."""
        return int(self.state.size)

    def counts(self) -> TransitionCounts:
        """The sparse counts ``n(s, a, s')`` with reward sums of this batch."""
        return TransitionCounts.from_transitions(
            self.state,
            self.action,
            self.next_state,
            self.reward,
            self.terminated,
            n_states=self.n_states,
            n_actions=self.n_actions,
        )

    def action_counts(self) -> NDArray[np.float64]:
        """Logged transitions per (cell, action), shape ``(S, A)``."""
        n = np.zeros((self.n_states, self.n_actions))
        np.add.at(n, (self.state, self.action), 1.0)
        return n

    def select(self, mask: ArrayLike) -> Batch:
        """The transitions where ``mask`` (shape ``(N,)``) is true, in the same order."""
        m = np.asarray(mask, dtype=bool)
        return Batch.from_arrays(
            self.state[m],
            self.action[m],
            self.reward[m],
            self.next_state[m],
            self.terminated[m],
            self.episode[m],
            n_states=self.n_states,
            n_actions=self.n_actions,
        )


def empirical_behaviour(batch: Batch) -> NDArray[np.float64]:
    """The operators' action frequencies per cell, ``π̂_b(a|s) = n(s, a) / n(s)``.

    Cells without any logged transition get the action frequencies pooled over the whole log:
    what the operators do "on average" is the best description of today's operation there,
    and it keeps every row a distribution.

    Returns:
        Shape ``(S, A)``; rows sum to 1.
    """
    n = batch.action_counts()
    pooled = n.sum(axis=0) + (batch.n_transitions == 0)  # an empty log: uniform
    visits = n.sum(axis=1, keepdims=True)
    out: NDArray[np.float64] = np.where(
        visits > 0, n / np.maximum(visits, 1.0), pooled / pooled.sum()
    )
    return out


@dataclass(frozen=True)
class Improvement:
    """A method's answer: the policy and, if the method makes one, its claim about ``ΔV``.

    ``ΔV = V^π(d0) − V^πb(d0)`` is the improvement of the start-distribution value over the
    behaviour policy. Reference methods (basic RL, SPIBB) return only ``policy``; the others
    are ``None`` for them.

    Attributes:
        policy: Shape ``(S, A)``; ``π(a|s)``, rows summing to 1.
        expected: E[ΔV] under the fitted model.
        sigma: σ(ΔV).
        guaranteed: The reported lower bound on ΔV at the method's confidence.
        probability: The reported P(ΔV > 0).
        verdict: ``"deploy"``, ``"not-better"`` or ``"collect-more-data"``.
        deferred: Shape ``(S,)``; cells where the method hands control back to the operators
            (its ``policy`` row there is only the operators' estimated distribution). ``None``
            for methods without deferral (the reference methods): their rows are acted on.
    """

    policy: NDArray[np.float64]
    expected: float | None = None
    sigma: float | None = None
    guaranteed: float | None = None
    probability: float | None = None
    verdict: str | None = None
    deferred: NDArray[np.bool_] | None = None

    def acting(self, behaviour: ArrayLike) -> NDArray[np.float64]:
        """The policy that really acts once deployed: ``behaviour`` in the deferred cells.

        In a deferred cell the operators act (the product's ``act`` answers "defer to the
        operator"), so what runs there is today's TRUE operation, not the log's estimate of it.

        Args:
            behaviour: Shape ``(S, A)``; the operators' true policy.

        Returns:
            Shape ``(S, A)``; ``policy`` with the deferred rows replaced by ``behaviour``.
        """
        if self.deferred is None:
            return self.policy
        pi_b = np.asarray(behaviour, dtype=np.float64)
        if pi_b.shape != self.policy.shape or self.deferred.shape != self.policy.shape[:1]:
            msg = (
                f"behaviour {pi_b.shape!r} and deferred {self.deferred.shape!r} must match "
                f"the policy {self.policy.shape!r}"
            )
            raise ValueError(msg)
        out: NDArray[np.float64] = np.where(self.deferred[:, None], pi_b, self.policy)
        return out
