"""Line-level checks of a CSV file, for error messages that name the row.

pyarrow parses a block (up to 2 MiB) at a time and reports a non-UTF-8 byte or an over-long
line without its row ("invalid UTF8 data", "straddling object ... try to increase block
size?", a setting the user cannot change). When it does, :func:`find_bad_line` reads the file
again line by line, holding at most one line of ``limit`` bytes, and names the first offender.
Lines are split at newlines, so a quoted field spanning lines shifts the count; such files
are rare and the message still names the line.
"""

from __future__ import annotations

import csv
from pathlib import Path

from core.errors import LogReadError

__all__ = ["find_bad_line", "find_ragged_row", "header_line", "line_too_long"]


def line_too_long(path: str, where: str, limit: int) -> LogReadError:
    """The error for a line longer than ``limit`` bytes."""
    msg = (
        f"Cannot read {path}: {where} is longer than the line length limit of {limit} bytes "
        f"({limit // (1 << 20)} MiB); a CSV log needs one step per line"
    )
    return LogReadError(msg, file=path, position=where, limit=limit)


def _not_text(path: str, where: str, err: UnicodeDecodeError) -> LogReadError:
    byte = err.object[err.start : err.start + 1]
    msg = (
        f"Cannot read {path}: {where} is not valid UTF-8 text (byte 0x{byte.hex()} at "
        f"position {err.start + 1} of the line)"
    )
    return LogReadError(msg, file=path, position=where)


def header_line(path: str, raw: bytes, limit: int) -> str:
    """The header line (``raw``: its bytes as read, at most ``limit + 1``) as text.

    Raises:
        LogReadError: The line is longer than ``limit`` or not UTF-8.
    """
    if len(raw) > limit or (len(raw) == limit and not raw.endswith(b"\n")):
        raise line_too_long(path, "the header line", limit)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise _not_text(path, "the header line", err) from None


def find_bad_line(path: Path, *, header: bool, limit: int) -> LogReadError | None:
    """The error for the first line that is over ``limit`` bytes or not UTF-8, if any."""
    text = str(path)
    with open(path, "rb") as file:
        number = 0 if header else 1
        while True:
            line = file.readline(limit + 1)
            if not line:
                return None
            where = f"data row {number}" if number else "the header line"
            if len(line) > limit:
                return line_too_long(text, where, limit)
            try:
                line.decode("utf-8")
            except UnicodeDecodeError as err:
                return _not_text(text, where, err)
            number += 1


def find_ragged_row(path: Path, *, delimiter: str, header: bool) -> LogReadError | None:
    """The error for the first data row whose number of fields differs from the first row's."""
    text = str(path)
    with open(path, encoding="utf-8-sig", errors="replace", newline="") as file:
        rows = csv.reader(file, delimiter=delimiter)
        try:
            expected = len(next(rows, []))
            for number, row in enumerate(rows, start=1 if header else 2):
                if row and len(row) != expected:
                    where = f"data row {number}"
                    shown = delimiter.join(row)[:80]
                    msg = (
                        f"Cannot read {text}: {where} has {len(row)} fields, expected "
                        f"{expected} ({shown!r})"
                    )
                    return LogReadError(msg, file=text, position=where, row=number)
        except csv.Error:
            return None
    return None
