"""The canonical transition table: one row per observed step, whatever the source format.

Readers (CSV, MCAP) yield chunks of this table as :class:`pandas.DataFrame` objects with the
columns below; everything downstream (grid, counts, coverage) reads only these names.

Columns, in order:
    ``episode`` (int64): episode id, dense from 0 in order of first appearance.
    ``step`` (int64): index of the step within its episode, from 0.
    ``time`` (float64): log time in seconds (NaN when the log has no time column).
    ``s.<dim>`` (float64): one column per state dimension, in the order of the log spec.
    ``action`` (float64): the action as logged (a code or a continuous value; binned later).
        NaN on a final-observation row.
    ``reward`` (float64): reward received for the step. NaN on a final-observation row.
    ``ns.<dim>`` (float64): the successor state. NaN where the row has no successor
        (final observation, or the last row of a recording).
    ``terminated`` (bool): the successor is a terminal state of the MDP (value 0 after it).
    ``truncated`` (bool): the episode was cut here (time limit, end of recording); the
        Bellman backup bootstraps through the successor if it is known.

A row with a NaN action is a final observation: it carries a state but no transition, and is
dropped by the counting stage. A row whose successor is NaN and that is not terminated carries
no transition either (there is nothing to bootstrap from) and is dropped too.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "ACTION",
    "EPISODE",
    "REWARD",
    "STEP",
    "TERMINATED",
    "TIME",
    "TRUNCATED",
    "canonical_columns",
    "next_state_columns",
    "state_columns",
]

EPISODE = "episode"
STEP = "step"
TIME = "time"
ACTION = "action"
REWARD = "reward"
TERMINATED = "terminated"
TRUNCATED = "truncated"


def state_columns(dims: Sequence[str]) -> list[str]:
    """Canonical names of the state columns for the state dimensions ``dims``."""
    return [f"s.{d}" for d in dims]


def next_state_columns(dims: Sequence[str]) -> list[str]:
    """Canonical names of the successor-state columns for the state dimensions ``dims``."""
    return [f"ns.{d}" for d in dims]


def canonical_columns(dims: Sequence[str]) -> list[str]:
    """All canonical column names, in order, for the state dimensions ``dims``."""
    return [
        EPISODE,
        STEP,
        TIME,
        *state_columns(dims),
        ACTION,
        REWARD,
        *next_state_columns(dims),
        TERMINATED,
        TRUNCATED,
    ]
