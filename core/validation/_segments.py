"""Episodes and segments of a log as trajectories, and the held-out split.

Every check of :mod:`core.validation` compares returns over *units* that each start at a
logged state: the log's episodes, cut into consecutive segments of at most ``H`` steps (see
docs/decisions.md, "Validation: segment horizon"). A continuing log (one long trajectory,
e.g. Wet Chicken's L = 10,000 steps) thus becomes ``⌈L / H⌉`` units; an episodic log whose
episodes are shorter than ``H`` keeps its episodes.

The horizon ``h_e`` of a unit, over which the model predicts its truncated return, must not
depend on what happened in it (a terminated unit predicted over its own length would be
conditioned on its outcome). A unit that was cut (by the segmentation, or by the end of the
log or of a truncated episode) has ``h_e`` = its length; a unit that ended in a terminal state
has ``h_e = min(H, L)``, ``L`` the longest episode of the log that did not terminate (∞ if all
did): what the segmentation, or the log's own episode limit as far as the log shows it, would
have allowed. Its observed return is exactly its ``h_e``-step truncated return, since the
terminal state earns 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.errors import SpecError
from core.improvement import Batch

__all__ = ["Segments", "Split", "default_horizon", "holdout", "segment"]

TAIL_WEIGHT = 0.01
"""The default segment horizon makes the discount weight of what lies beyond it ``γ^H ≤ 1 %``."""


def default_horizon(gamma: float, tail: float = TAIL_WEIGHT) -> int:
    """``H = ⌈log(tail) / log γ⌉``, the shortest horizon with ``γ^H ≤ tail`` (γ = 0.95: 90)."""
    if not 0.0 < gamma < 1.0 or not 0.0 < tail < 1.0:
        msg = f"need γ and tail in (0, 1), got γ = {gamma!r}, tail = {tail!r}"
        raise SpecError(msg, gamma=gamma, tail=tail)
    return max(1, math.ceil(math.log(tail) / math.log(gamma) - 1e-12))


@dataclass(frozen=True, eq=False)
class Segments:
    """Trajectory units (episodes or segments) of a log, each starting at a logged state.

    Attributes:
        n_states: Number of cells S.
        n_actions: Number of actions A.
        state: Shape ``(N,)``; cell of every step, units consecutive and in time order.
        action: Shape ``(N,)``; logged action.
        reward: Shape ``(N,)``; reward.
        indptr: Shape ``(E + 1,)``; unit ``e`` holds steps ``indptr[e]:indptr[e + 1]``.
        terminated: Shape ``(E,)``; whether the unit's last step entered the terminal state.
        horizon: Shape ``(E,)``; ``h_e``, the horizon its return is predicted over (module
            docstring); ``h_e ≥`` its length.
    """

    n_states: int
    n_actions: int
    state: NDArray[np.int64]
    action: NDArray[np.int64]
    reward: NDArray[np.float64]
    indptr: NDArray[np.int64]
    terminated: NDArray[np.bool_]
    horizon: NDArray[np.int64]

    @property
    def n_units(self) -> int:
        """Number of units E."""
        return int(self.indptr.size - 1)

    @property
    def lengths(self) -> NDArray[np.int64]:
        """Shape ``(E,)``; logged steps per unit."""
        return np.diff(self.indptr)

    @property
    def start(self) -> NDArray[np.int64]:
        """Shape ``(E,)``; the cell each unit starts in."""
        return self.state[self.indptr[:-1]]

    @property
    def owner(self) -> NDArray[np.int64]:
        """Shape ``(N,)``; the unit of every step."""
        return np.repeat(np.arange(self.n_units, dtype=np.int64), self.lengths)

    @property
    def step(self) -> NDArray[np.int64]:
        """Shape ``(N,)``; the step's index t within its unit."""
        return np.arange(self.state.size, dtype=np.int64) - self.indptr[self.owner]

    def returns(self, gamma: float) -> NDArray[np.float64]:
        """Shape ``(E,)``; observed discounted returns ``Σ_t γ^t r_t`` of the units."""
        weighted = self.reward * gamma ** self.step.astype(np.float64)
        return np.bincount(self.owner, weights=weighted, minlength=self.n_units).astype(float)


def _cuts(batch: Batch, horizon: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Unit index of every transition of ``batch`` and whether each episode start is new."""
    n = batch.n_transitions
    new_episode = np.ones(n, dtype=bool)
    new_episode[1:] = batch.episode[1:] != batch.episode[:-1]
    episode_start = np.maximum.accumulate(np.where(new_episode, np.arange(n), 0))
    position = np.arange(n) - episode_start
    new_unit = new_episode | (position % horizon == 0)
    return np.cumsum(new_unit) - 1, new_episode


def _units(batch: Batch, unit: NDArray[np.int64], horizon: int, cap: int | None) -> Segments:
    n_units = int(unit[-1]) + 1 if unit.size else 0
    lengths = np.bincount(unit, minlength=n_units)
    indptr = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    last = indptr[1:] - 1
    terminated = batch.terminated[last] if n_units else np.zeros(0, dtype=bool)
    h = np.where(terminated, horizon if cap is None else min(horizon, cap), lengths)
    return Segments(
        batch.n_states,
        batch.n_actions,
        batch.state.copy(),
        batch.action.copy(),
        batch.reward.copy(),
        indptr,
        np.asarray(terminated, dtype=bool),
        np.maximum(h, lengths).astype(np.int64),
    )


def _episode_limit(batch: Batch) -> int | None:
    """The longest episode that did not terminate (the log's evident limit), if any."""
    n = batch.n_transitions
    if n == 0:
        return None
    _, new_episode = _cuts(batch, n)
    first = np.flatnonzero(new_episode)
    lengths = np.diff(np.append(first, n))
    cut = ~batch.terminated[np.append(first[1:], n) - 1]
    return int(lengths[cut].max()) if cut.any() else None


def segment(batch: Batch, horizon: int) -> Segments:
    """The log's episodes cut into consecutive segments of at most ``horizon`` steps.

    Args:
        batch: The logged transitions (each episode's steps contiguous and in time order).
        horizon: ``H ≥ 1``; e.g. :func:`default_horizon`.

    Returns:
        The units, in log order.
    """
    if horizon < 1:
        msg = f"the segment horizon must be at least 1 step, got {horizon!r}"
        raise SpecError(msg, horizon=horizon)
    unit, _ = _cuts(batch, horizon)
    return _units(batch, unit, horizon, _episode_limit(batch))


@dataclass(frozen=True, eq=False)
class Split:
    """A log split into a training part and held-out validation units.

    Attributes:
        train: The training transitions; every unit is its own episode.
        validation: The held-out transitions, likewise.
        train_units: The training units as trajectories.
        validation_units: The held-out units as trajectories.
    """

    train: Batch
    validation: Batch
    train_units: Segments
    validation_units: Segments


def holdout(batch: Batch, horizon: int, rng: np.random.Generator, *, every: int = 5) -> Split:
    """Hold out every ``every``-th unit (episode or segment), from a random offset.

    Spreading the held-out units evenly over the log keeps both parts representative of
    the whole of it, also when the operation drifts over a continuing log; the offset is
    drawn from ``rng`` so that the rule is seeded. A held-out segment of a continuing
    trajectory touches its training neighbours only through its first and last state, and
    given its start state its future is independent of the past (docs/decisions.md,
    "Validation: in-sample dependence").

    Args:
        batch: The logged transitions.
        horizon: Segment horizon ``H`` (see :func:`segment`).
        rng: Source of the offset.
        every: Hold out one unit in ``every`` (≥ 2).

    Returns:
        The two batches (each unit its own episode id) and the two sets of units.
    """
    if every < 2:
        msg = f"hold out one unit in `every` ≥ 2, got {every!r}"
        raise SpecError(msg, every=every)
    if horizon < 1:
        msg = f"the segment horizon must be at least 1 step, got {horizon!r}"
        raise SpecError(msg, horizon=horizon)
    unit, _ = _cuts(batch, horizon)
    held = (unit + int(rng.integers(every))) % every == 0
    cap = _episode_limit(batch)
    parts = []
    for mask in (~held, held):
        renumbered = np.unique(unit[mask], return_inverse=True)[1].astype(np.int64)
        part = Batch.from_arrays(
            batch.state[mask],
            batch.action[mask],
            batch.reward[mask],
            batch.next_state[mask],
            batch.terminated[mask],
            renumbered,
            n_states=batch.n_states,
            n_actions=batch.n_actions,
        )
        parts.append((part, _units(part, renumbered, horizon, cap)))
    (train, train_units), (validation, validation_units) = parts
    return Split(train, validation, train_units, validation_units)
