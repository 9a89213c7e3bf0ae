"""One streaming pass over the log: transition counts, clipping, and what episodes did.

Each canonical chunk (see :mod:`core.table`) is binned on the grid and reduced to
:class:`~core.counts.TransitionCounts` with ``from_transitions``; chunks are added with ``+``
(pairwise, see :class:`_CountStack`).
Memory is O(chunk + nnz) plus one float per step for the episodes' rewards, which the model
check needs (the discount is only known at solve time, so returns cannot be summed here).

Rules:
    * A row is a transition if it has an action and either a successor or ``terminated``.
      Rows without one (final observations, the last row of a recording) are dropped from
      the counts by rule, but their state still counts as observed.
    * Held-out episodes (see :class:`Holdout`) are left out of the counts and kept for the
      model check.
    * An episode's reward sequence holds every step with an action and a reward, including
      a last step whose successor is unknown: the reward was received.
    * Steps must arrive in (episode, step) order, as canonical chunks have them; a step out of
      that order is a :class:`~core.errors.LogReadError`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from core import table
from core.counts import TransitionCounts
from core.errors import LogReadError, SpecError
from core.grid import Grid
from core.within_cell import PositionMoments

__all__ = ["Episodes", "Holdout", "Steps", "Tally", "tally"]

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@dataclass(frozen=True)
class Holdout:
    """Which episodes are held out of the fit (for an out-of-sample model check).

    An episode is held out when a hash of ``(seed, episode id)`` — splitmix64, mapped to
    [0, 1) — is below ``fraction``. The rule is per episode and needs no state, so it is the
    same in every chunk and every pass, and reproducible from the seed.

    Attributes:
        fraction: Share of episodes held out, in [0, 1).
        seed: Seed of the hash.
    """

    fraction: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction < 1.0:
            msg = f"the hold-out fraction must lie in [0, 1), got {self.fraction!r}"
            raise SpecError(msg, fraction=self.fraction)

    def held_out(self, episode: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Shape ``(n,)``: whether each episode id is held out."""
        if self.fraction == 0.0:
            return np.zeros(episode.shape, dtype=bool)
        with np.errstate(over="ignore"):
            z = episode.astype(np.uint64) + np.uint64(self.seed) * _GOLDEN + _GOLDEN
            z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
            z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
            z = z ^ (z >> np.uint64(31))
        return np.asarray((z >> np.uint64(11)).astype(np.float64) / 2.0**53 < self.fraction)


@dataclass(frozen=True, eq=False)
class Episodes:
    """Per episode: start cell, outcome and rewards (never the states; never the raw table).

    Attributes:
        start_cell: Shape ``(E,)``; cell of the episode's first state (step 0), −1 if the log
            has no step 0 for it.
        terminated: Shape ``(E,)``; whether the episode ended in a terminal state (its return
            is then complete).
        held_out: Shape ``(E,)``; whether the episode was left out of the counts.
        reward_indptr: Shape ``(E + 1,)``; the rewards of episode ``e`` are
            ``rewards[reward_indptr[e]:reward_indptr[e + 1]]``, in step order.
        rewards: Shape ``(n_steps,)``.
    """

    start_cell: NDArray[np.int64]
    terminated: NDArray[np.bool_]
    held_out: NDArray[np.bool_]
    reward_indptr: NDArray[np.int64]
    rewards: NDArray[np.float64]

    @property
    def n_episodes(self) -> int:
        """Number of episodes E."""
        return int(self.start_cell.size)

    @property
    def lengths(self) -> NDArray[np.int64]:
        """Shape ``(E,)``: steps with a reward per episode."""
        return np.diff(self.reward_indptr)

    def returns(self, gamma: float) -> NDArray[np.float64]:
        """Shape ``(E,)``: observed discounted returns ``Σ_t γ^t r_t`` over each episode's steps."""
        owner = np.repeat(np.arange(self.n_episodes), self.lengths)
        step = np.arange(self.rewards.size) - self.reward_indptr[owner]
        weighted = self.rewards * gamma ** step.astype(np.float64)
        return np.bincount(owner, weights=weighted, minlength=self.n_episodes).astype(np.float64)


@dataclass(frozen=True, eq=False)
class Steps:
    """Every transition of the log on the grid, in log order (held-out episodes included).

    What an improvement method and the off-policy checks need (:class:`core.improvement.Batch`
    is built from it): 4 integers, a float and a flag per transition, never the states.

    Attributes:
        state: Shape ``(N,)``; cell of the state.
        action: Shape ``(N,)``; action index.
        reward: Shape ``(N,)``; reward.
        next_state: Shape ``(N,)``; successor cell (0 where ``terminated``).
        terminated: Shape ``(N,)``; whether the successor is terminal.
        episode: Shape ``(N,)``; episode id (as in :class:`Episodes`).
    """

    state: NDArray[np.int64]
    action: NDArray[np.int64]
    reward: NDArray[np.float64]
    next_state: NDArray[np.int64]
    terminated: NDArray[np.bool_]
    episode: NDArray[np.int64]

    FIELDS = ("state", "action", "reward", "next_state", "terminated", "episode")


@dataclass(frozen=True, eq=False)
class Tally:
    """Everything the pass over the log collects.

    Attributes:
        counts: Transition counts of the fitted (not held-out) episodes.
        episodes: Per-episode records.
        rows: Rows read.
        dropped: Rows without a transition (dropped from the counts by rule).
        clipped: Shape ``(d,)``; state values outside the edges, per dimension (``s.*``).
        clipped_rows: Rows with at least one clipped state value.
        clipped_successors: Transitions whose successor had a clipped value (``ns.*``; in a
            time series these are mostly the next row's state again).
        clipped_actions: Continuous actions outside a binned action's edges.
        steps: Every transition (None for a model stored before they were kept).
        positions: Per pair, the moments of every transition's position within its cell
            (:mod:`core.within_cell`; held-out episodes included, as they describe the
            operators, not the fit); None without a binned dimension, or for a model
            stored before they were kept.
    """

    counts: TransitionCounts
    episodes: Episodes
    rows: int
    dropped: int
    clipped: NDArray[np.int64]
    clipped_rows: int
    clipped_successors: int
    clipped_actions: int
    steps: Steps | None = None
    positions: PositionMoments | None = None


class _CountStack:
    """Adds chunk counts like a binary counter: two sums of equally many chunks are merged.

    Each ``+`` re-sorts both operands, so adding every chunk to one running total costs
    O(k² · chunk) for k chunks when the distinct transitions keep growing; merging equal-sized
    partial sums costs O(k log k · chunk) and holds at most log₂ k partial sums.
    """

    def __init__(self, n_states: int, n_actions: int) -> None:
        self._empty = TransitionCounts.empty(n_states, n_actions)
        self._stack: list[tuple[int, TransitionCounts]] = []

    def push(self, counts: TransitionCounts) -> None:
        level = 0
        while self._stack and self._stack[-1][0] == level:
            counts = self._stack.pop()[1] + counts
            level += 1
        self._stack.append((level, counts))

    def total(self) -> TransitionCounts:
        out = self._empty
        for _, counts in reversed(self._stack):
            out = counts + out
        return out


@dataclass
class _Acc:
    counts: _CountStack
    clipped: NDArray[np.int64]
    start: dict[int, int] = field(default_factory=dict)
    terminated: set[int] = field(default_factory=set)
    lengths: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    last: tuple[int, int] | None = None
    rewards: list[NDArray[np.float64]] = field(default_factory=list)
    steps: list[tuple[NDArray[np.generic], ...]] = field(default_factory=list)
    seen: int = -1
    rows: int = 0
    dropped: int = 0
    clipped_rows: int = 0
    clipped_successors: int = 0
    clipped_actions: int = 0
    positions: PositionMoments | None = None


def tally(
    chunks: Iterable[pd.DataFrame],
    grid: Grid,
    *,
    holdout: Holdout | None = None,
    progress: Callable[[int], None] | None = None,
) -> Tally:
    """Reduce the canonical chunks to counts, clipping statistics and episode records.

    Args:
        chunks: Canonical chunks (episode ids dense from 0, see :mod:`core.table`).
        grid: The grid; its dimension names select the ``s.*``/``ns.*`` columns.
        holdout: Episodes to leave out of the counts; default none.
        progress: Called with the number of rows read so far after each chunk.

    Returns:
        The tally.

    Raises:
        SpecError: A value the grid cannot place (an unknown action or discrete value).
    """
    rule = holdout or Holdout()
    s_cols = table.state_columns(grid.names)
    ns_cols = table.next_state_columns(grid.names)
    acc = _Acc(_CountStack(grid.n_cells, grid.n_actions), np.zeros(len(grid.dims), np.int64))
    if not all(d.discrete for d in grid.dims):
        acc.positions = PositionMoments.empty(len(grid.dims))
    for chunk in chunks:
        _add_chunk(acc, chunk, grid, rule, s_cols, ns_cols)
        if progress is not None:
            progress(acc.rows)
    return Tally(
        acc.counts.total(),
        _episodes(acc, rule),
        acc.rows,
        acc.dropped,
        acc.clipped,
        acc.clipped_rows,
        acc.clipped_successors,
        acc.clipped_actions,
        _steps(acc),
        acc.positions,
    )


def _steps(acc: _Acc) -> Steps:
    dtypes = (np.int64, np.int64, np.float64, np.int64, np.bool_, np.int64)
    columns = zip(*acc.steps, strict=True) if acc.steps else [()] * len(dtypes)
    return Steps(
        *(
            np.concatenate([np.zeros(0, dtype=t), *c]).astype(t)
            for t, c in zip(dtypes, columns, strict=True)
        )
    )


def _add_chunk(
    acc: _Acc,
    chunk: pd.DataFrame,
    grid: Grid,
    rule: Holdout,
    s_cols: list[str],
    ns_cols: list[str],
) -> None:
    episode = chunk[table.EPISODE].to_numpy(dtype=np.int64)
    step = chunk[table.STEP].to_numpy(dtype=np.int64)
    action = chunk[table.ACTION].to_numpy(dtype=np.float64)
    reward = chunk[table.REWARD].to_numpy(dtype=np.float64)
    terminated = chunk[table.TERMINATED].to_numpy(dtype=bool)
    nexts = chunk[ns_cols].to_numpy(dtype=np.float64)

    states = chunk[s_cols].to_numpy(dtype=np.float64)
    cell, clipped_dims = grid.locate_dims(states)
    state = grid.ravel(cell)
    acc.clipped += np.count_nonzero(clipped_dims, axis=0)
    acc.clipped_rows += int(np.count_nonzero(clipped_dims.any(axis=1)))
    acc.rows += len(chunk)
    if episode.size:
        acc.seen = max(acc.seen, int(episode.max()))

    first = step == 0
    acc.start.update(zip(episode[first].tolist(), state[first].tolist(), strict=True))
    acc.terminated.update(episode[terminated].tolist())

    acted = np.isfinite(action) & np.isfinite(reward)
    _record_steps(acc, episode[acted], step[acted])
    acc.rewards.append(reward[acted])

    has_next = np.isfinite(nexts).all(axis=1)
    is_transition = acted & (has_next | terminated)
    acc.dropped += int(np.count_nonzero(~is_transition))
    keep = is_transition & ~rule.held_out(episode)
    # Successors of every transition (held-out ones too: the improvement's own split needs them).
    to_cell = is_transition & has_next & ~terminated
    next_cell = np.zeros(len(chunk), dtype=np.int64)
    if to_cell.all():
        # The usual time-series chunk: no row selection, so no copies of the state block.
        next_cell, clipped_next = grid.locate(nexts)
    elif to_cell.any():
        next_cell[to_cell], clipped_next = grid.locate(nexts[to_cell])
    else:
        clipped_next = np.zeros(0, dtype=bool)
    acc.clipped_successors += int(np.count_nonzero(clipped_next & keep[to_cell]))
    action_index = grid.action_index(np.where(is_transition, action, grid.action.points[0]))
    acc.steps.append(
        tuple(
            x[is_transition] for x in (state, action_index, reward, next_cell, terminated, episode)
        )
    )
    if acc.positions is not None:
        acc.positions = acc.positions + PositionMoments.of(
            (state * grid.n_actions + action_index)[is_transition],
            grid.positions(states[is_transition], cell[is_transition]),
            grid.n_cells * grid.n_actions,
        )
    if not keep.all():
        state, action, next_cell = state[keep], action[keep], next_cell[keep]
        reward, terminated, action_index = reward[keep], terminated[keep], action_index[keep]
    if not grid.action.discrete:
        lo, hi = grid.action.points[0], grid.action.points[-1]
        acc.clipped_actions += int(np.count_nonzero((action < lo) | (action > hi)))
    acc.counts.push(
        TransitionCounts.from_transitions(
            state,
            action_index,
            next_cell,
            reward,
            terminated,
            n_states=grid.n_cells,
            n_actions=grid.n_actions,
        )
    )


def _record_steps(acc: _Acc, episode: NDArray[np.int64], step: NDArray[np.int64]) -> None:
    """Count the steps per episode, checking that they come in (episode, step) order.

    Canonical chunks hold each episode's rows contiguously, in step order, episodes numbered
    in order of appearance (:mod:`core.table`), so the rewards arrive in episode order and
    one float per step is all that must be kept.

    Raises:
        LogReadError: A step arrives out of that order.
    """
    if episode.size == 0:
        return
    de, ds = np.diff(episode), np.diff(step)
    bad = np.flatnonzero(~((de > 0) | ((de == 0) & (ds > 0))))
    head = (int(episode[0]), int(step[0]))
    clash: tuple[tuple[int, int], tuple[int, int]] | None = None
    if bad.size:
        k = int(bad[0])
        clash = (int(episode[k]), int(step[k])), (int(episode[k + 1]), int(step[k + 1]))
    elif acc.last is not None and head <= acc.last:
        clash = acc.last, head
    if clash is not None:
        (e0, s0), (e1, s1) = clash
        msg = (
            f"steps out of order: episode {e1} step {s1} comes after episode {e0} step {s0}; "
            "each episode's rows must be contiguous and in step order"
        )
        raise LogReadError(msg, episode=e1, step=s1)
    acc.last = (int(episode[-1]), int(step[-1]))
    first, end = int(episode[0]), int(episode[-1]) + 1
    if acc.lengths.size < end:
        acc.lengths = np.concatenate([acc.lengths, np.zeros(end - acc.lengths.size, np.int64)])
    acc.lengths[first:end] += np.bincount(episode - first, minlength=end - first)


def _episodes(acc: _Acc, rule: Holdout) -> Episodes:
    n = acc.seen + 1
    start = np.full(n, -1, dtype=np.int64)
    if acc.start:
        ids = np.fromiter(acc.start.keys(), dtype=np.int64, count=len(acc.start))
        start[ids] = np.fromiter(acc.start.values(), dtype=np.int64, count=len(acc.start))
    terminated = np.zeros(n, dtype=bool)
    terminated[list(acc.terminated)] = True
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(acc.lengths, out=indptr[1 : acc.lengths.size + 1])
    indptr[acc.lengths.size + 1 :] = indptr[acc.lengths.size]
    rewards = np.concatenate([np.zeros(0), *acc.rewards])
    return Episodes(start, terminated, rule.held_out(np.arange(n, dtype=np.int64)), indptr, rewards)
