"""The policy table and report, filtered and paged, as JSON, CSV or Parquet.

A :class:`~service.filters.CellFilter` selects (ξ, cell) rows: the solution for one ξ, cells
with or without data, then a page of ``limit`` rows from ``offset`` in table order (solutions
in request order, cells in id order). The same selection gives the JSON table, the CSV
(:func:`core.report.policy_table` of the selected report) and the Parquet file, and the
report with each solution's ``cells`` cut to the selected rows.
"""

from __future__ import annotations

import io

import pyarrow as pa
import pyarrow.parquet as pq

from core.report import CellPolicy, Report, Solution, policy_table
from service.filters import CellFilter
from service.schemas import PolicyTable, PolicyTableRow

__all__ = [
    "PARQUET_MEDIA_TYPE",
    "TABLE_SCHEMA",
    "select",
    "table_csv",
    "table_json",
    "table_parquet",
]

PARQUET_MEDIA_TYPE = "application/vnd.apache.parquet"
"""Parquet's IANA media type."""

_FLOATS = pa.list_(pa.float64())
TABLE_SCHEMA = pa.schema(
    [
        ("cell", pa.int64()),
        ("index", pa.list_(pa.int64())),
        ("bounds", pa.list_(_FLOATS)),
        ("visits", pa.int64()),
        ("deferred", pa.bool_()),
        ("action_visits", pa.list_(pa.int64())),
        ("q", _FLOATS),
        ("sigma_q", _FLOATS),
        ("q_u", _FLOATS),
        ("probs", _FLOATS),
        ("action", pa.int64()),
        ("xi", pa.float64()),
    ]
)
"""The Parquet table's columns: the JSON table's fields, in its order, lists kept as lists."""


def select(report: Report, cells: CellFilter) -> tuple[Report, int]:
    """The report cut to the selected rows, and how many rows matched before paging.

    Raises:
        SpecError: ``cells.xi`` is not one of the report's ξ (422, naming them).
    """
    solutions = report.solutions if cells.xi is None else [report.solution(cells.xi)]
    kept = [[c for c in s.cells if cells.keeps(c.visits)] for s in solutions]
    total = sum(len(k) for k in kept)
    start, room = cells.offset, cells.limit
    paged: list[Solution] = []
    for solution, rows in zip(solutions, kept, strict=True):
        page: list[CellPolicy] = rows[start:]
        start = max(0, start - len(rows))
        if room is not None:
            page = page[:room]
            room -= len(page)
        paged.append(solution.model_copy(update={"cells": page}))
    return report.model_copy(update={"solutions": paged}), total


def _rows(report: Report) -> list[PolicyTableRow]:
    return [PolicyTableRow(xi=s.xi, **c.model_dump()) for s in report.solutions for c in s.cells]


def table_json(report: Report, cells: CellFilter) -> PolicyTable:
    """The selected rows as the JSON table (``count``: rows matched before paging)."""
    selected, total = select(report, cells)
    return PolicyTable(data=_rows(selected), count=total)


def table_csv(report: Report, cells: CellFilter) -> str:
    """The selected rows as CSV text (:func:`core.report.policy_table`)."""
    return policy_table(select(report, cells)[0])


def table_parquet(report: Report, cells: CellFilter) -> bytes:
    """The selected rows as a Parquet file with the columns of :data:`TABLE_SCHEMA`."""
    rows = [r.model_dump() for r in _rows(select(report, cells)[0])]
    out = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(rows, schema=TABLE_SCHEMA), out)
    return out.getvalue()
