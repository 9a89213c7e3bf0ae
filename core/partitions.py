"""Partitioned logs: read, grid and count each file on its own, then merge the tallies exactly.

A partitioned dataset is an ordered list of log files (one per shift, unit or upload). Each
file is reduced by :func:`count_partition` — a pure function of (file, spec, grid) that a
process pool or a Dask worker can run anywhere the file is readable — and :func:`merge` adds
the results: transition counts add (reward sums add; reward M2 merge with Chan's formula,
the ``+`` of :class:`~core.counts.TransitionCounts` that the chunked pass uses), episode
records and steps are concatenated with the episode ids shifted.

The episode rule at file boundaries: **a file is a recording of its own.** Episodes never
continue from one file into the next; the last row of a file that has no successor in that
file ends its episode as a truncation, exactly as at the end of a single-file recording
(:mod:`core.logs._assemble`), so the transition that would cross the boundary is not
counted. Episode ids are numbered through the files in the order given (file 0's episodes
first). When files are cut at episode boundaries — the usual case for per-shift or
per-unit logs — the merged tally equals the tally of the concatenated log: the same
counts, episodes and steps. An episode key that appears in two files makes two episodes.
Why: any other rule makes partition ``k`` depend on partition ``k − 1``, which serialises the
reading that the partitioning is meant to spread.

Hold-out episodes are picked by the global episode id, as in a single pass; since a
partition does not know its global ids until the partitions before it are counted, a
partition is counted with every episode in, and with a hold-out fraction above 0
:func:`merge` rebuilds the fitted counts from the steps (so they must have been kept).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from core import table
from core.counts import TransitionCounts
from core.fitted import FittedModel
from core.grid import DEFAULT_MAX_CELLS, Grid, fit_grid, resolved_spec
from core.log_pass import Episodes, Holdout, Steps, Tally, tally
from core.logs import LogStats, read_log
from core.logs.reader import DEFAULT_CHUNK_ROWS
from core.spec import EstimatorSpec, GridSpec, LogSpec
from core.within_cell import PositionMoments

__all__ = [
    "Mapper",
    "PartitionCounts",
    "count_partition",
    "fit_partitions",
    "merge",
    "merge_stats",
    "read_partitions",
]

Mapper = Callable[[Callable[[str], "PartitionCounts"], Sequence[str]], Iterable["PartitionCounts"]]
"""Maps a one-argument function over the partitions' paths, returning results in order:
the builtin ``map``, ``Executor.map``, or a Dask ``client.map`` + ``gather``."""


@dataclass(frozen=True, eq=False)
class PartitionCounts:
    """What one partition reduces to: its tally (episode ids from 0) and its read statistics.

    Attributes:
        tally: The partition's tally with every episode in the counts (no hold-out).
        stats: The reader's statistics of the file.
    """

    tally: Tally
    stats: LogStats


def count_partition(
    path: str | Path,
    spec: LogSpec,
    grid: Grid,
    *,
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    keep_steps: bool = True,
) -> PartitionCounts:
    """Read one partition, place it on the grid and count it.

    Args:
        path: The partition's log file.
        spec: How to read it (the same spec for every partition).
        grid: The fitted grid (the same for every partition).
        chunk_rows: Largest chunk read at once, in rows.
        keep_steps: Whether to return the per-transition steps (5 numbers a transition;
            needed for a hold-out and for the improvement methods, not for the counts).

    Returns:
        The partition's counts, episode records and statistics.

    Raises:
        LogReadError: The file cannot be read or holds bad data.
        SpecError: A value the grid cannot place.
    """
    stats = LogStats()
    result = tally(read_log(path, spec, chunk_rows=chunk_rows, stats=stats), grid)
    if not keep_steps:
        result = replace(result, steps=None)
    return PartitionCounts(result, stats)


def _pairwise_sum(counts: list[TransitionCounts]) -> TransitionCounts:
    """Sum in a balanced tree: each ``+`` re-sorts both sides, so a running total is O(k²)."""
    while len(counts) > 1:
        pairs = [a + b for a, b in zip(counts[::2], counts[1::2], strict=False)]
        counts = pairs + ([counts[-1]] if len(counts) % 2 else [])
    return counts[0]


def merge(parts: Sequence[PartitionCounts], holdout: Holdout | None = None) -> Tally:
    """Merge the partitions' tallies, in partition order, into the tally of the whole dataset.

    Args:
        parts: One result of :func:`count_partition` per partition, in partition order.
        holdout: Episodes (by global id) to leave out of the counts; default none.

    Returns:
        The dataset's tally. Counts are exact sums; rewards are float sums, equal to a single
        pass's up to the order of the additions (bit for bit when the sums are exact, e.g.
        rewards on a binary grid). With a hold-out, ``clipped_successors`` and
        ``clipped_actions`` count every episode's transitions, not only the fitted ones.

    Raises:
        ValueError: No partition, partitions on different grids, or a hold-out while some
            partition was counted without its steps.
    """
    if not parts:
        msg = "merge needs at least one partition, got none"
        raise ValueError(msg)
    rule = holdout or Holdout()
    tallies = [p.tally for p in parts]
    offsets = np.cumsum([0, *(t.episodes.n_episodes for t in tallies)])
    n_episodes = int(offsets[-1])
    have_steps = all(t.steps is not None for t in tallies)
    steps = _merge_steps(tallies, offsets) if have_steps else None
    if rule.fraction == 0.0:
        counts = _pairwise_sum([t.counts for t in tallies])
    elif steps is None:
        msg = "a hold-out needs every partition's steps; count them with keep_steps=True"
        raise ValueError(msg)
    else:
        counts = _fitted_counts(steps, rule, tallies[0].counts)
    return Tally(
        counts,
        _merge_episodes(tallies, rule, n_episodes),
        sum(t.rows for t in tallies),
        sum(t.dropped for t in tallies),
        np.sum([t.clipped for t in tallies], axis=0).astype(np.int64),
        sum(t.clipped_rows for t in tallies),
        sum(t.clipped_successors for t in tallies),
        sum(t.clipped_actions for t in tallies),
        steps,
        _merge_positions(tallies),
    )


def _merge_positions(tallies: Sequence[Tally]) -> PositionMoments | None:
    """Sums of the partitions' position moments (every transition's, as in one pass)."""
    parts = [t.positions for t in tallies if t.positions is not None]
    if len(parts) < len(tallies):
        return None
    out = parts[0]
    for p in parts[1:]:
        out = out + p
    return out


def _fitted_counts(steps: Steps, rule: Holdout, like: TransitionCounts) -> TransitionCounts:
    keep = ~rule.held_out(steps.episode)
    return TransitionCounts.from_transitions(
        steps.state[keep],
        steps.action[keep],
        steps.next_state[keep],
        steps.reward[keep],
        steps.terminated[keep],
        n_states=like.n_states,
        n_actions=like.n_actions,
    )


def _merge_steps(tallies: Sequence[Tally], offsets: NDArray[np.int64]) -> Steps:
    parts = [t.steps for t in tallies if t.steps is not None]
    fields = {name: np.concatenate([getattr(s, name) for s in parts]) for name in Steps.FIELDS[:-1]}
    episode = np.concatenate([s.episode + off for s, off in zip(parts, offsets, strict=False)])
    return Steps(**fields, episode=episode.astype(np.int64))


def _merge_episodes(tallies: Sequence[Tally], rule: Holdout, n: int) -> Episodes:
    records = [t.episodes for t in tallies]
    lengths = np.concatenate([np.zeros(0, np.int64), *(e.lengths for e in records)])
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(lengths, out=indptr[1:])
    return Episodes(
        np.concatenate([np.zeros(0, np.int64), *(e.start_cell for e in records)]),
        np.concatenate([np.zeros(0, bool), *(e.terminated for e in records)]),
        rule.held_out(np.arange(n, dtype=np.int64)),
        indptr,
        np.concatenate([np.zeros(0), *(e.rewards for e in records)]),
    )


def merge_stats(stats: Sequence[LogStats]) -> LogStats:
    """The read statistics of the whole dataset: sums of the partitions' (time: the hull).

    Columns are the first partition's; warnings are every partition's, prefixed by its file.
    """
    out = LogStats(path="", format=stats[0].format if stats else "")
    for s in stats:
        out.rows_read += s.rows_read
        out.rows += s.rows
        out.transitions += s.transitions
        out.episodes += s.episodes
        out.final_observations += s.final_observations
        out.terminated += s.terminated
        out.truncated += s.truncated
        for reason, n in s.dropped.items():
            out.count_dropped(reason, n)
        out.observe_times(s.time_min, s.time_max)
        out.warnings.extend(f"{Path(s.path).name}: {w}" for w in s.warnings)
    out.columns = list(stats[0].columns) if stats else []
    out.complete = bool(stats) and all(s.complete for s in stats)
    return out


def read_partitions(
    paths: Sequence[str | Path],
    spec: LogSpec,
    *,
    chunk_rows: int = DEFAULT_CHUNK_ROWS,
    stats: list[LogStats] | None = None,
) -> Iterator[pd.DataFrame]:
    """The canonical chunks of every partition in turn, as one canonical table.

    Episode ids are numbered through the files by the file-boundary rule above, so
    ``tally(read_partitions(...))`` is ``merge`` of the partitions' ``count_partition``.

    Args:
        paths: The partitions, in order.
        spec: How to read them.
        chunk_rows: Largest chunk, in rows.
        stats: Receives one :class:`LogStats` per partition read, in order.

    Raises:
        LogReadError: A partition cannot be read (naming its file).
    """
    offset = 0
    for path in paths:
        part = LogStats()
        if stats is not None:
            stats.append(part)
        for chunk in read_log(path, spec, chunk_rows=chunk_rows, stats=part):
            yield (
                chunk.assign(**{table.EPISODE: chunk[table.EPISODE] + offset}) if offset else chunk
            )
        offset += part.episodes


def fit_partitions(
    paths: Sequence[str | Path],
    spec: LogSpec,
    grid: GridSpec | None,
    estimator: EstimatorSpec,
    *,
    mapper: Mapper = map,
    holdout: float = 0.0,
    seed: int = 0,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> FittedModel:
    """Fit a model on a partitioned log: the grid in one pass, the counts per partition.

    Args:
        paths: The partitions, in order (episode ids are numbered in this order).
        spec: The log spec, the same for every partition.
        grid: The grid spec; None for the automatic grid (:mod:`core.grid.auto`), fitted on
            every partition's rows.
        estimator: The estimator spec.
        mapper: Runs :func:`count_partition` over the paths (``map`` here; a pool or a Dask
            client's map on a cluster). Results must come back in path order.
        holdout: Fraction of episodes held out (see :func:`core.fitted.fit_model`).
        seed: Seed of the hold-out hash.
        max_cells: Cap on the number of grid cells.

    Returns:
        The fitted model, equal to ``fit_model`` on the concatenated log when the files are cut
        at episode boundaries.

    Raises:
        SpecError: The grid does not fit the data or the caps.
        LogReadError: A partition cannot be read.
        EstimationError: No partition holds a transition.
        ValueError: ``paths`` is empty.
    """
    if not paths:
        msg = "a partitioned dataset needs at least one file, got none"
        raise ValueError(msg)
    names = [str(p) for p in paths]
    fitted = fit_grid(
        grid,
        lambda: read_partitions(names, spec),
        state=spec.state,
        action_labels=spec.action_labels,
        max_cells=max_cells,
    )
    rule = Holdout(holdout, seed)
    # A partial of a module-level function pickles, so process pools can run it too.
    one = functools.partial(count_partition, spec=spec, grid=fitted)
    merged = merge(list(mapper(one, names)), rule)
    merged.counts.require_data()
    grid_spec = resolved_spec(fitted) if grid is None else grid
    return FittedModel(spec, grid_spec, estimator, fitted, merged, rule)
