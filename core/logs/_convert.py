"""Turn raw columns (CSV strings, decoded MCAP values) into checked numeric step arrays.

Both readers hand over a :class:`RawBatch`: for every spec key one raw column, either a
pyarrow string array (CSV, empty fields are null) or a list of decoded Python values (MCAP).
:func:`convert_batch` converts each role, classifies every bad value (missing, non-numeric,
NaN/infinite, unknown action, invalid flag, not aligned) and either raises a
:class:`~core.errors.LogReadError` for the first bad row (``invalid: reject``) or marks the bad
rows for dropping and counts them by reason (``invalid: drop``).

Each conversion has a vectorised fast path and an element-wise slow path; the slow path is the
authority on what a value means and runs only on batches where the fast path fails.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Protocol

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

from core.errors import LogReadError
from core.logs.stats import LogStats
from core.spec import LogSpec

__all__ = ["NOT_ALIGNED", "Locator", "RawBatch", "StepBatch", "convert_batch"]

RawColumn = Any  # a pyarrow string array (CSV) or a list of decoded values (MCAP)

OK, MISSING, NON_NUMERIC, NON_FINITE, UNKNOWN_ACTION, INVALID_FLAG, UNALIGNED = range(7)

REASONS = {
    MISSING: "missing value",
    NON_NUMERIC: "non-numeric value",
    NON_FINITE: "NaN or infinite value",
    UNKNOWN_ACTION: "unknown action",
    INVALID_FLAG: "invalid flag",
    UNALIGNED: "no aligned message",
}

TRUE = ("1", "true", "1.0", "t", "yes")
FALSE = ("", "0", "false", "0.0", "f", "no")


class _NotAligned:
    """Marker for a topic-qualified key that has no message within the alignment tolerance."""

    def __repr__(self) -> str:
        return "no message within the tolerance"


NOT_ALIGNED: Any = _NotAligned()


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


# --------------------------------------------------------------------------------------------
# Per-value classification (the slow path, and the definition of what a value means)
# --------------------------------------------------------------------------------------------


def _float_of(v: Any) -> tuple[float, int]:
    if v is None or (isinstance(v, str) and v.strip() == ""):
        return math.nan, MISSING
    if v is NOT_ALIGNED:
        return math.nan, UNALIGNED
    if isinstance(v, numbers.Real):
        x = float(v)
    elif isinstance(v, str) and "_" not in v:
        # float() would accept "1_000"; CSV readers do not, and neither do we.
        try:
            x = float(v)
        except ValueError:
            return math.nan, NON_NUMERIC
    else:
        return math.nan, NON_NUMERIC
    return x, OK if math.isfinite(x) else NON_FINITE


def _flag_of(v: Any) -> tuple[bool, int]:
    if v is None:
        return False, OK
    if v is NOT_ALIGNED:
        return False, UNALIGNED
    if isinstance(v, bool | np.bool_):
        return bool(v), OK
    if isinstance(v, numbers.Real) and v in (0, 1):
        return bool(v), OK
    if isinstance(v, str):
        text = v.strip().lower()
        if text in TRUE:
            return True, OK
        if text in FALSE:
            return False, OK
    return False, INVALID_FLAG


def _as_list(col: RawColumn) -> list[Any]:
    return col.to_pylist() if isinstance(col, pa.Array) else list(col)


# --------------------------------------------------------------------------------------------
# Column conversions: (values, problem codes)
# --------------------------------------------------------------------------------------------


def to_float(col: RawColumn, decimal: str = ".") -> tuple[NDArray[np.float64], NDArray[np.int8]]:
    """Convert a raw column to float64 with a problem code per value (0 = fine)."""
    fast = _to_float_fast(col, decimal)
    if fast is not None:
        return fast
    values = _as_list(col)
    if decimal != ".":
        values = [v.replace(decimal, ".") if isinstance(v, str) else v for v in values]
    pairs = [_float_of(v) for v in values]
    out = np.fromiter((p[0] for p in pairs), dtype=np.float64, count=len(pairs))
    codes = np.fromiter((p[1] for p in pairs), dtype=np.int8, count=len(pairs))
    return out, codes


def _to_float_fast(
    col: RawColumn, decimal: str
) -> tuple[NDArray[np.float64], NDArray[np.int8]] | None:
    try:
        if isinstance(col, pa.Array):
            if decimal != "." and pa.types.is_string(col.type):
                col = pc.replace_substring(col, decimal, ".")
            cast = pc.cast(col, pa.float64())
            missing = cast.is_null().to_numpy(zero_copy_only=False)
            out = cast.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
        else:
            # numpy turns None into NaN and parses numeric strings; objects and empty strings
            # raise, which sends the batch to the slow path.
            out = np.array(col, dtype=np.float64)
            if out.shape != (len(col),):
                return None
            missing = np.zeros(len(col), dtype=bool)
            for i in np.flatnonzero(np.isnan(out)):
                missing[i] = col[i] is None
    except (pa.ArrowInvalid, TypeError, ValueError):
        return None
    codes = np.zeros(out.shape, dtype=np.int8)
    codes[~np.isfinite(out)] = NON_FINITE
    codes[missing] = MISSING
    return out, codes


def to_time(col: RawColumn, decimal: str = ".") -> tuple[NDArray[np.float64], NDArray[np.int8]]:
    """Times in seconds, with problem codes.

    Numbers are taken as seconds. Text that is not a number is read as an ISO 8601 time and
    becomes seconds since 1970-01-01 UTC; a time without a zone is taken as UTC, since a log
    rarely says its zone and a wrong but consistent offset changes no duration. A ROS time
    (``sec`` and ``nanosec`` fields) becomes ``sec + nanosec / 1e9``. Float seconds since 1970
    resolve about 0.2 µs, far below any step of a plant log.
    """
    values, codes = to_float(col, decimal)
    bad = np.flatnonzero(codes == NON_NUMERIC)
    if bad.size and isinstance(col, pa.Array) and pa.types.is_string(col.type):
        parsed = _iso_seconds(col.take(pa.array(bad)))
        if parsed is not None:
            values[bad] = parsed
            codes[bad] = OK
            bad = np.empty(0, dtype=np.intp)
    if bad.size:
        raw = _as_list(col)
        for i in bad:
            seconds = _seconds_of(raw[i])
            if seconds is not None:
                values[i], codes[i] = seconds, OK
    return values, codes


def _iso_seconds(text: Any) -> NDArray[np.float64] | None:
    """Vectorised ISO 8601 parse of a string array (all or nothing), in seconds."""
    for kind in (pa.timestamp("ns"), pa.timestamp("ns", tz="UTC")):
        try:
            stamps = pc.cast(text, kind)
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
            continue
        ns = stamps.cast(pa.int64()).to_numpy(zero_copy_only=False)
        seconds: NDArray[np.float64] = ns / 1e9
        return seconds
    return None


def _seconds_of(v: Any) -> float | None:
    if isinstance(v, str):
        try:
            stamp = datetime.fromisoformat(v.strip())
        except ValueError:
            return None
        if stamp.tzinfo is None:
            stamp = stamp.replace(tzinfo=UTC)
        return stamp.timestamp()
    sec = v.get("sec") if isinstance(v, dict) else getattr(v, "sec", None)
    nanosec = v.get("nanosec") if isinstance(v, dict) else getattr(v, "nanosec", None)
    if isinstance(sec, numbers.Real) and isinstance(nanosec, numbers.Real):
        return float(sec) + float(nanosec) / 1e9
    return None


def to_label(col: RawColumn, labels: Sequence[str]) -> tuple[NDArray[np.float64], NDArray[np.int8]]:
    """Map text actions to their index in ``labels`` (float64), with problem codes."""
    if isinstance(col, pa.Array) and pa.types.is_string(col.type):
        index = pc.index_in(col, value_set=pa.array(list(labels), pa.string()))
        out = index.to_numpy(zero_copy_only=False).astype(np.float64)
        missing = col.is_null().to_numpy(zero_copy_only=False)
        codes = np.zeros(out.shape, dtype=np.int8)
        codes[np.isnan(out)] = UNKNOWN_ACTION
        codes[missing] = MISSING
        return out, codes
    lookup = {label: float(i) for i, label in enumerate(labels)}
    values = _as_list(col)
    out = np.full(len(values), np.nan)
    codes = np.zeros(len(values), dtype=np.int8)
    for i, v in enumerate(values):
        if v is None or v == "":
            codes[i] = MISSING
        elif v is NOT_ALIGNED:
            codes[i] = UNALIGNED
        elif (code := lookup.get(v if isinstance(v, str) else str(v))) is None:
            codes[i] = UNKNOWN_ACTION
        else:
            out[i] = code
    return out, codes


def to_flag(col: RawColumn) -> tuple[NDArray[np.bool_], NDArray[np.int8]]:
    """Convert true/false or 1/0 flags (empty = false), with problem codes."""
    if isinstance(col, pa.Array) and pa.types.is_boolean(col.type):
        flags = col.fill_null(False).to_numpy(zero_copy_only=False).astype(bool)
        return flags, np.zeros(len(flags), dtype=np.int8)
    if isinstance(col, pa.Array) and pa.types.is_string(col.type):
        text = pc.utf8_lower(pc.utf8_trim_whitespace(col.fill_null("")))
        value_set = pa.array([*FALSE, *TRUE], pa.string())
        index = pc.index_in(text, value_set=value_set).to_numpy(zero_copy_only=False)
        index = index.astype(np.float64)
        codes = np.where(np.isnan(index), INVALID_FLAG, OK).astype(np.int8)
        return index >= len(FALSE), codes
    values = _as_list(col)
    fast = np.array(values) if values else np.zeros(0, dtype=bool)
    if fast.dtype == np.bool_ and fast.shape == (len(values),):
        return fast, np.zeros(len(values), dtype=np.int8)
    pairs = [_flag_of(v) for v in values]
    out = np.fromiter((p[0] for p in pairs), dtype=bool, count=len(pairs))
    codes = np.fromiter((p[1] for p in pairs), dtype=np.int8, count=len(pairs))
    return out, codes


def to_key(col: RawColumn) -> tuple[NDArray[np.int64], list[Any], NDArray[np.int8]]:
    """Episode identifiers as codes into a list of distinct values, with problem codes.

    Returns:
        ``(codes, values, problems)``: ``codes`` has shape ``(n,)`` with -1 where the value is
        missing, ``values[code]`` is the identifier as logged.
    """
    if isinstance(col, pa.Array):
        encoded = col if pa.types.is_dictionary(col.type) else pc.dictionary_encode(col)
        codes = encoded.indices.fill_null(-1).to_numpy(zero_copy_only=False).astype(np.int64)
        values: list[Any] = encoded.dictionary.to_pylist()
    else:
        raw = np.empty(len(col), dtype=object)
        raw[:] = list(col)
        factor, uniques = pd.factorize(raw)
        codes = np.asarray(factor, dtype=np.int64)
        values = list(uniques)
    by_value = np.zeros(len(values) + 1, dtype=np.int8)  # the last entry serves code -1
    by_value[-1] = MISSING
    for i, v in enumerate(values):
        if v is NOT_ALIGNED:
            by_value[i] = UNALIGNED
        elif v == "":
            by_value[i] = MISSING
    return codes, values, by_value[codes]


# --------------------------------------------------------------------------------------------
# The batch
# --------------------------------------------------------------------------------------------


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
    value = _as_list(raw.columns[key][i : i + 1])[0]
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
