"""Assemble checked step batches into canonical table chunks (episodes, steps, successors).

Rules (the same for every source format):

- A new episode starts at the first row, where the episode key changes, after a row flagged
  terminated or truncated, after a final-observation row, and where the time advances by more
  than ``episode_gap``. Exception: a final-observation row right after a flagged row (and with
  the same episode key) belongs to that row's episode; it is the successor that the flagged row
  ends in, which a truncated row needs to bootstrap from.
- Timeseries layout: the successor of a row is the next row of the same episode. The last row
  of an episode or of the recording without a successor is a truncation, never a terminal state.
- A dropped row (``invalid: drop``) removes the transition into it as well as its own: the row
  before it gets no successor (NaN, not truncated: the episode goes on), rather than the row
  after the gap, which would invent a transition that never happened. It does not split the
  episode, so the empirical start-state distribution is not changed by dropped rows.
- Time must not go backwards within an episode; an episode key must not come back after another
  key (its rows must be contiguous).

The last kept row of every batch is held back until the next batch shows whether it has a
successor, so chunk boundaries are invisible in the output.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from core import table
from core.errors import LogReadError
from core.logs._convert import Locator, StepBatch
from core.logs.stats import LogStats
from core.spec import LogSpec

__all__ = ["Assembler"]

_FIELDS = ("rows", "episode", "time", "state", "action", "reward", "next_state")
_FLAGS = ("terminated", "truncated", "final")


class Assembler:
    """Turns a stream of :class:`StepBatch` into canonical chunks, carrying one row between them.

    Args:
        spec: The log specification.
        locator: Describes positions for error messages.
        stats: Receives row, transition, episode and time statistics.
        time_key: The name to report for the time in error messages.
    """

    def __init__(self, spec: LogSpec, locator: Locator, stats: LogStats, time_key: str) -> None:
        self._spec = spec
        self._locator = locator
        self._stats = stats
        self._time_key = time_key
        self._carry: dict[str, NDArray[np.generic]] | None = None
        self._carry_episode = -1
        self._carry_step = 0
        self._last_dropped = False
        self._ids: dict[object, int] = {}
        self._names: list[object] = []
        self._seen: set[int] = set()
        self._state_cols = table.state_columns(spec.state)
        self._next_cols = table.next_state_columns(spec.state)

    @property
    def episodes(self) -> int:
        """Number of episodes started so far."""
        return self._carry_episode + 1

    def push(self, batch: StepBatch) -> pd.DataFrame | None:
        """Add a batch; return the rows whose successor is now known (``None``: none yet)."""
        n = len(batch.rows)
        if n == 0:
            return None
        prev_kept = np.concatenate([[not self._last_dropped], batch.keep[:-1]])
        self._last_dropped = not bool(batch.keep[-1])
        kept = np.flatnonzero(batch.keep)
        if kept.size == 0:
            return None
        cols = self._select(batch, kept)
        after_drop = ~prev_kept[kept]
        if self._carry is not None:
            cols = {k: np.concatenate([self._carry[k], v]) for k, v in cols.items()}
            after_drop = np.concatenate([[False], after_drop])
        return self._emit(cols, after_drop, last=False)

    def finish(self) -> pd.DataFrame | None:
        """End of the recording: return the held-back row (``None`` if there is none)."""
        if self._carry is None:
            return None
        carry, self._carry = self._carry, None
        # The carried row was already numbered; emit it without renumbering.
        return self._emit(carry, np.zeros(1, dtype=bool), last=True, renumber=False)

    def _global_ids(self, batch: StepBatch) -> NDArray[np.int64]:
        """Episode codes of the batch mapped to ids that are stable across batches."""
        if batch.episode is None:
            return np.zeros(len(batch.rows), dtype=np.int64)
        lookup = np.empty(len(batch.episode_values) + 1, dtype=np.int64)
        lookup[-1] = -1
        for i, value in enumerate(batch.episode_values):
            if value not in self._ids:
                self._ids[value] = len(self._names)
                self._names.append(value)
            lookup[i] = self._ids[value]
        ids: NDArray[np.int64] = lookup[batch.episode]
        return ids

    def _select(self, batch: StepBatch, kept: NDArray[np.intp]) -> dict[str, NDArray[np.generic]]:
        n = len(batch.rows)
        cols: dict[str, NDArray[np.generic]] = {
            "rows": batch.rows,
            "episode": self._global_ids(batch),
            "time": batch.time,
            "state": batch.state,
            "action": batch.action,
            "reward": batch.reward,
            "next_state": batch.next_state if batch.next_state is not None else np.empty((n, 0)),
            "terminated": batch.terminated,
            "truncated": batch.truncated,
            "final": batch.final,
        }
        if kept.size == n:
            return cols
        return {k: v[kept] for k, v in cols.items()}

    def _emit(
        self,
        cols: dict[str, NDArray[np.generic]],
        after_drop: NDArray[np.bool_],
        *,
        last: bool,
        renumber: bool = True,
    ) -> pd.DataFrame | None:
        n = len(cols["rows"])
        if renumber:
            episode, step, start = self._number(cols)
        else:
            episode = np.array([self._carry_episode], dtype=np.int64)
            step = np.array([self._carry_step], dtype=np.int64)
            start = np.ones(1, dtype=bool)
        final = cols["final"].astype(bool, copy=False)
        terminated = cols["terminated"].astype(bool, copy=False)
        truncated = cols["truncated"].astype(bool, copy=False)
        state = cols["state"].astype(np.float64, copy=False)
        seg_end = np.ones(n, dtype=bool)
        seg_end[:-1] = start[1:]
        has_next = np.zeros(n, dtype=bool)
        if self._spec.layout == "timeseries":
            has_next[:-1] = ~final[:-1] & ~start[1:] & ~after_drop[1:]
            next_state = np.full_like(state, np.nan)
            next_state[:-1] = np.where(has_next[:-1, None], state[1:], np.nan)
        else:
            next_state = cols["next_state"].astype(np.float64, copy=False)
            has_next = np.asarray(~np.isnan(next_state).any(axis=1), dtype=bool)
        if not last:
            # The last row waits for the next batch (its successor and episode end are unknown).
            self._carry = {k: v[-1:].copy() for k, v in cols.items()}
            self._carry_episode = int(episode[-1])
            self._carry_step = int(step[-1])
            keep = slice(0, n - 1)
        else:
            keep = slice(0, n)
        truncated_out = (truncated | (seg_end & ~has_next & ~terminated)) & ~final
        frame = self._frame(
            episode[keep],
            step[keep],
            cols["time"][keep].astype(np.float64, copy=False),
            state[keep],
            cols["action"][keep].astype(np.float64, copy=False),
            cols["reward"][keep].astype(np.float64, copy=False),
            next_state[keep],
            terminated[keep],
            truncated_out[keep],
        )
        self._count(frame, final[keep], has_next[keep])
        return frame if len(frame) else None

    def _number(
        self, cols: dict[str, NDArray[np.generic]]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """Episode ids, step indices and episode starts; checks contiguity and time order."""
        n = len(cols["rows"])
        carried = self._carry is not None
        keys = cols["episode"]
        time = cols["time"].astype(np.float64, copy=False)
        final = cols["final"].astype(bool, copy=False)
        flagged = (
            cols["terminated"].astype(bool, copy=False) | cols["truncated"].astype(bool, copy=False)
        ) & ~final
        start = np.zeros(n, dtype=bool)
        key_change = np.zeros(n, dtype=bool)
        if n > 1:
            key_change[1:] = keys[1:] != keys[:-1]
            # (Final observations exist only in the timeseries layout.)
            attach = final[1:] & ~key_change[1:]
            start[1:] = key_change[1:] | final[:-1] | (flagged[:-1] & ~attach)
            if self._spec.episode_gap is not None:
                start[1:] |= np.diff(time) > self._spec.episode_gap
        if not carried:
            start[0] = True
            key_change[0] = True
        self._check_contiguous(cols, np.flatnonzero(key_change))
        self._check_time(cols, time, start)
        base = self._carry_episode
        episode = base + np.cumsum(start, dtype=np.int64)
        index = np.arange(n, dtype=np.int64)
        starts = start.copy()
        starts[0] = True
        seg = np.maximum.accumulate(np.where(starts, index, 0))
        step = index - seg
        if carried:
            step[seg == 0] += self._carry_step
        return episode, step, start

    def _check_contiguous(self, cols: dict[str, NDArray[np.generic]], at: NDArray[np.intp]) -> None:
        if self._spec.episode is None:
            return
        for i in at:
            gid = int(cols["episode"][i])
            key = self._names[gid]
            if gid in self._seen:
                row = int(cols["rows"][i])
                where = self._locator.where(row, self._spec.episode)
                expected = "a new episode identifier (the rows of an episode must be contiguous)"
                msg = (
                    f"Cannot read {self._locator.path}: {where}: expected {expected}, "
                    f"found {key!r} again"
                )
                raise LogReadError(
                    msg,
                    file=self._locator.path,
                    row=row,
                    column=self._spec.episode,
                    expected=expected,
                    found=repr(key),
                )
            self._seen.add(gid)

    def _check_time(
        self,
        cols: dict[str, NDArray[np.generic]],
        time: NDArray[np.float64],
        start: NDArray[np.bool_],
    ) -> None:
        if len(time) < 2:
            return
        back = (time[1:] < time[:-1]) & ~start[1:]
        if not back.any():
            return
        i = int(np.argmax(back)) + 1
        row = int(cols["rows"][i])
        where = self._locator.where(row, self._time_key)
        before, found = float(time[i - 1]), float(time[i])
        expected = f"a time ≥ {before!r} (time must not go backwards within an episode)"
        msg = f"Cannot read {self._locator.path}: {where}: expected {expected}, found {found!r}"
        raise LogReadError(
            msg,
            file=self._locator.path,
            row=row,
            column=self._time_key,
            expected=expected,
            found=repr(found),
        )

    def _frame(
        self,
        episode: NDArray[np.int64],
        step: NDArray[np.int64],
        time: NDArray[np.float64],
        state: NDArray[np.float64],
        action: NDArray[np.float64],
        reward: NDArray[np.float64],
        next_state: NDArray[np.float64],
        terminated: NDArray[np.bool_],
        truncated: NDArray[np.bool_],
    ) -> pd.DataFrame:
        data: dict[str, NDArray[np.generic]] = {
            table.EPISODE: episode.astype(np.int64, copy=False),
            table.STEP: step.astype(np.int64, copy=False),
            table.TIME: time,
        }
        data.update({c: state[:, j] for j, c in enumerate(self._state_cols)})
        data[table.ACTION] = action
        data[table.REWARD] = reward
        data.update({c: next_state[:, j] for j, c in enumerate(self._next_cols)})
        data[table.TERMINATED] = terminated.astype(bool, copy=False)
        data[table.TRUNCATED] = truncated.astype(bool, copy=False)
        return pd.DataFrame(data, copy=False)

    def _count(
        self, frame: pd.DataFrame, final: NDArray[np.bool_], has_next: NDArray[np.bool_]
    ) -> None:
        stats = self._stats
        terminated = frame[table.TERMINATED].to_numpy()
        stats.rows += len(frame)
        stats.final_observations += int(final.sum())
        stats.transitions += int((~final & (has_next | terminated)).sum())
        stats.terminated += int(terminated.sum())
        stats.truncated += int(frame[table.TRUNCATED].to_numpy().sum())
        if len(frame):
            times = frame[table.TIME].to_numpy()
            if not np.isnan(times).all():
                stats.observe_times(float(np.nanmin(times)), float(np.nanmax(times)))
        stats.episodes = self.episodes
