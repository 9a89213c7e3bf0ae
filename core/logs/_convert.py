"""Turn raw columns (CSV strings, decoded MCAP values) into checked numeric step arrays.

Both readers hand over a :class:`RawBatch`: for every spec key one raw column, either a
pyarrow string array (CSV, empty fields are null) or a list of decoded Python values (MCAP).
:func:`convert_batch` converts each role, classifies every bad value (missing, non-numeric,
NaN/infinite, unknown action, invalid flag, not aligned) and either raises a
:class:`~core.errors.LogReadError` for the first bad row (``invalid: reject``) or marks the bad
rows for dropping and counts them by reason (``invalid: drop``).

The per-value meaning and the column conversions are in :mod:`core.logs._values`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from core.errors import LogReadError
from core.logs._values import (
    INVALID_FLAG,
    MISSING,
    NON_FINITE,
    OK,
    REASONS,
    UNKNOWN_ACTION,
    RawColumn,
    as_list,
    to_flag,
    to_float,
    to_key,
    to_label,
    to_time,
)
from core.logs.stats import LogStats
from core.spec import LogSpec

__all__ = ["Locator", "RawBatch", "StepBatch", "convert_batch"]


class Locator(Protocol):
    """Says where a value sits in the file, for error messages."""

    path: str

    def where(self, row: int, key: str) -> str:
        """``"row 5, column 'x'"`` or ``"message 5 on topic '/s', field 'x'"``."""
        ...

    def expected(self, code: int, key: str) -> str | None:
        """A source-specific 'expected' text for a problem code, or ``None`` for the default."""
        ...


@dataclass
class RawBatch:
    """Raw values of one batch of rows (CSV data rows or MCAP step messages).

    Attributes:
        columns: One raw column per spec key, each of length ``n``.
        rows: Shape ``(n,)``; 1-based data row (CSV) or step-message number (MCAP).
        time: Shape ``(n,)``; the time in seconds to use when the spec has no time key (MCAP
            log time), else ``None``.
    """

    columns: dict[str, RawColumn]
    rows: NDArray[np.int64]
    time: NDArray[np.float64] | None = None


@dataclass
class StepBatch:
    """Checked numeric values of one batch, one entry per raw row (dropped rows included).

    Attributes:
        rows: Shape ``(n,)``; row or message numbers (1-based).
        keep: Shape ``(n,)``; False for rows dropped as invalid.
        episode: Shape ``(n,)``; episode codes into ``episode_values`` (-1: missing), or
            ``None`` without an episode key.
        episode_values: The distinct episode identifiers of the batch, as logged.
        time: Shape ``(n,)``; seconds, NaN without a time.
        state: Shape ``(n, d)``.
        action: Shape ``(n,)``; NaN on final-observation rows.
        reward: Shape ``(n,)``; NaN on final-observation rows.
        next_state: Shape ``(n, d)`` for the transitions layout (NaN: not logged), else ``None``.
        terminated: Shape ``(n,)``.
        truncated: Shape ``(n,)``.
        final: Shape ``(n,)``; final-observation rows (state, no action and reward).
    """

    rows: NDArray[np.int64]
    keep: NDArray[np.bool_]
    episode: NDArray[np.int64] | None
    episode_values: list[Any]
    time: NDArray[np.float64]
    state: NDArray[np.float64]
    action: NDArray[np.float64]
    reward: NDArray[np.float64]
    next_state: NDArray[np.float64] | None
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    final: NDArray[np.bool_]


def convert_batch(raw: RawBatch, spec: LogSpec, locator: Locator, stats: LogStats) -> StepBatch:
    """Convert and check one raw batch; raise on the first bad row or mark bad rows dropped.

    Args:
        raw: The raw columns.
        spec: The log specification (keys, layout, ``invalid`` policy, CSV decimal).
        locator: Describes positions for error messages.
        stats: Receives the dropped-row counts.

    Returns:
        The checked batch; with ``invalid: drop`` its ``keep`` mask marks the surviving rows.

    Raises:
        LogReadError: With ``invalid: reject``, for the first row that has a bad value.
    """
    n = len(raw.rows)
    decimal = spec.decimal if spec.format == "csv" else "."
    problems: list[tuple[str, NDArray[np.int8]]] = []

    def number(key: str) -> NDArray[np.float64]:
        values, codes = to_float(raw.columns[key], decimal)
        problems.append((key, codes))
        return values

    state = np.column_stack([number(k) for k in spec.state]) if n else np.empty((0, 0))
    state = state.reshape(n, len(spec.state))

    if spec.action_labels is None:
        action, action_codes = to_float(raw.columns[spec.action], decimal)
    else:
        action, action_codes = to_label(raw.columns[spec.action], spec.action_labels)
    reward, reward_codes = to_float(raw.columns[spec.reward], decimal)
    final = np.zeros(n, dtype=bool)
    if spec.layout == "timeseries":
        # A row with a state but neither action nor reward is a final observation: it only
        # provides the successor of the row before it.
        final = _absent(action, action_codes) & _absent(reward, reward_codes)
        action_codes = np.where(final, OK, action_codes).astype(np.int8)
        reward_codes = np.where(final, OK, reward_codes).astype(np.int8)
    problems += [(spec.action, action_codes), (spec.reward, reward_codes)]

    terminated = _flags(raw, spec.terminated, n, problems)
    truncated = _flags(raw, spec.truncated, n, problems)

    next_state = None
    if spec.next_state is not None:
        columns = []
        for key in spec.next_state:
            values, codes = to_float(raw.columns[key], decimal)
            # A successor need not be logged when there is none to bootstrap from.
            ends = terminated | truncated
            codes = np.where(ends & _absent(values, codes), OK, codes).astype(np.int8)
            problems.append((key, codes))
            columns.append(values)
        next_state = np.column_stack(columns) if n else np.empty((0, len(columns)))

    if spec.time is not None:
        time, codes = to_time(raw.columns[spec.time], decimal)
        problems.append((spec.time, codes))
    elif raw.time is not None:
        time = raw.time
    else:
        time = np.full(n, np.nan)

    episode = None
    episode_values: list[Any] = []
    if spec.episode is not None:
        episode, episode_values, codes = to_key(raw.columns[spec.episode])
        problems.append((spec.episode, codes))

    keep = _apply_policy(raw, spec, locator, stats, problems)
    return StepBatch(
        rows=raw.rows,
        keep=keep,
        episode=episode,
        episode_values=episode_values,
        time=time,
        state=state,
        action=np.where(final, np.nan, action),
        reward=np.where(final, np.nan, reward),
        next_state=next_state,
        terminated=terminated & ~final,
        truncated=truncated & ~final,
        final=final,
    )


def _absent(values: NDArray[np.float64], codes: NDArray[np.int8]) -> NDArray[np.bool_]:
    """Missing, or NaN (the way binary encodings without nulls say 'no value')."""
    absent: NDArray[np.bool_] = (codes == MISSING) | ((codes == NON_FINITE) & np.isnan(values))
    return absent


def _flags(
    raw: RawBatch, key: str | None, n: int, problems: list[tuple[str, NDArray[np.int8]]]
) -> NDArray[np.bool_]:
    if key is None:
        return np.zeros(n, dtype=bool)
    values, codes = to_flag(raw.columns[key])
    problems.append((key, codes))
    return values


def _apply_policy(
    raw: RawBatch,
    spec: LogSpec,
    locator: Locator,
    stats: LogStats,
    problems: list[tuple[str, NDArray[np.int8]]],
) -> NDArray[np.bool_]:
    n = len(raw.rows)
    bad = np.zeros(n, dtype=bool)
    for _, codes in problems:
        bad |= codes != OK
    if not bad.any():
        return np.ones(n, dtype=bool)
    if spec.invalid == "reject":
        first = int(np.argmax(bad))
        key, codes = next((k, c) for k, c in problems if c[first] != OK)
        raise _value_error(raw, spec, locator, first, key, int(codes[first]))
    # Count each dropped row once, under the reason of its first bad key (in spec order).
    reason = np.zeros(n, dtype=np.int8)
    for _, codes in problems:
        reason = np.where(reason == OK, codes, reason).astype(np.int8)
    for code, label in REASONS.items():
        stats.count_dropped(label, int(np.count_nonzero(reason == code)))
    return ~bad


def _value_error(
    raw: RawBatch, spec: LogSpec, locator: Locator, i: int, key: str, code: int
) -> LogReadError:
    value = as_list(raw.columns[key][i : i + 1])[0]
    found = "an empty value" if code == MISSING else repr(value)
    expected = locator.expected(code, key) or _default_expected(code, key, spec)
    row = int(raw.rows[i])
    where = locator.where(row, key)
    msg = f"Cannot read {locator.path}: {where}: expected {expected}, found {found}"
    return LogReadError(msg, file=locator.path, row=row, column=key, expected=expected, found=found)


def _default_expected(code: int, key: str, spec: LogSpec) -> str:
    if code == UNKNOWN_ACTION:
        return f"one of the action labels {spec.action_labels!r}"
    if code == INVALID_FLAG:
        return "true/false or 1/0"
    if code == NON_FINITE:
        return "a finite number"
    if key == spec.episode:
        return "an episode identifier"
    if key == spec.time:
        return "a time (seconds, or ISO 8601 text)"
    if key == spec.action and spec.action_labels is not None:
        return f"one of the action labels {spec.action_labels!r}"
    if key == spec.action:
        return "a number (set action_labels for text actions)"
    return "a number"
