"""Values of a log: what each raw value means, and vectorised conversions of raw columns.

A raw column is a pyarrow string array (CSV, empty fields are null) or a list of decoded
Python values (MCAP). Each conversion returns the values and a problem code per value (see
:data:`REASONS`); it has a vectorised fast path and an element-wise slow path, and the slow
path is the authority on what a value means and runs only where the fast path fails.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from datetime import UTC, datetime
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray

__all__ = [
    "FALSE",
    "INVALID_FLAG",
    "MISSING",
    "NON_FINITE",
    "NON_NUMERIC",
    "NOT_ALIGNED",
    "OK",
    "REASONS",
    "TRUE",
    "UNALIGNED",
    "UNKNOWN_ACTION",
    "RawColumn",
    "as_list",
    "to_flag",
    "to_float",
    "to_key",
    "to_label",
    "to_time",
]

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


def as_list(col: RawColumn) -> list[Any]:
    """The raw column as a Python list."""
    return col.to_pylist() if isinstance(col, pa.Array) else list(col)


# --------------------------------------------------------------------------------------------
# Column conversions: (values, problem codes)
# --------------------------------------------------------------------------------------------


def to_float(col: RawColumn, decimal: str = ".") -> tuple[NDArray[np.float64], NDArray[np.int8]]:
    """Convert a raw column to float64 with a problem code per value (0 = fine)."""
    fast = _to_float_fast(col, decimal)
    if fast is not None:
        return fast
    values = as_list(col)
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
    (``sec`` and ``nanosec`` fields) becomes ``sec + nanosec / 1e9``; a float resolves
    seconds since 1970 to a fraction of a microsecond, far below any step of a plant log.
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
        raw = as_list(col)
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
    values = as_list(col)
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
    values = as_list(col)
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
