"""Throughput of ``fit_model``'s two passes (grid, counting) on canonical chunks, vs a baseline.

Two logs of ``--rows`` rows in chunks of 500 000, three state dimensions on a 20 × 20 × 20
grid (one quantile, one uniform without range, one explicit edges), five actions:

* ``plant``: a slow random walk (consecutive states close together), so the distinct
  (s, a, s') triples stay few, as in a real process log;
* ``random``: independent states every step, the worst case (almost every transition is a
  new triple).

Baseline, in the same run: the counting pass done the naive way, adding each chunk's counts to
one running total (``total = total + chunk``), against ``core.log_pass``'s binary-counter merge.
The chunks are generated into memory first, so the figures are the passes alone.

Usage: ``.venv/bin/python bench/pipeline_fit.py [--rows 2000000]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._common import peak_rss_mib, print_environment
from core import TransitionCounts, table
from core.grid import Grid, fit_grid
from core.log_pass import tally
from core.spec import PipelineSpec

T = TypeVar("T")

CHUNK = 500_000
SPEC = PipelineSpec.model_validate(
    {
        "log": {"format": "csv", "state": ["a", "b", "c"], "action": "u", "reward": "r"},
        "grid": {
            "dims": [
                {"name": "a", "kind": "quantile", "bins": 20},
                {"name": "b", "kind": "uniform", "bins": 20},
                {"name": "c", "kind": "edges", "edges": np.linspace(-3, 3, 21).tolist()},
            ]
        },
        "solve": {"xi": 1.0, "gamma": 0.9},
    }
)


def source(rows: int, kind: str) -> Iterator[pd.DataFrame]:
    rng = np.random.default_rng(0)
    last = np.zeros(3)
    for start in range(0, rows, CHUNK):
        n = min(CHUNK, rows - start)
        idx = np.arange(start, start + n)
        if kind == "plant":
            steps = rng.normal(0, 0.05, size=(n, 3))
            x = np.vstack([last, last + np.cumsum(steps, axis=0)])
            x = np.clip(x, -3, 3)
            last = x[-1]
        else:
            x = rng.normal(size=(n + 1, 3))
        yield pd.DataFrame(
            {
                "episode": idx // 1000,
                "step": idx % 1000,
                "time": np.nan,
                "s.a": x[:-1, 0],
                "s.b": x[:-1, 1],
                "s.c": x[:-1, 2],
                "action": rng.integers(0, 5, n).astype(float),
                "reward": rng.normal(size=n),
                "ns.a": x[1:, 0],
                "ns.b": x[1:, 1],
                "ns.c": x[1:, 2],
                "terminated": False,
                "truncated": False,
            }
        )


def naive_tally(chunks: Iterator[pd.DataFrame], grid: Grid) -> TransitionCounts:
    """Baseline counting pass: every chunk added to one running total."""
    s_cols, ns_cols = table.state_columns(grid.names), table.next_state_columns(grid.names)
    total = TransitionCounts.empty(grid.n_cells, grid.n_actions)
    for chunk in chunks:
        s, _ = grid.locate(chunk[s_cols].to_numpy())
        ns, _ = grid.locate(chunk[ns_cols].to_numpy())
        a = grid.action_index(chunk["action"].to_numpy())
        total = total + TransitionCounts.from_transitions(
            s, a, ns, chunk["reward"].to_numpy(), chunk["terminated"].to_numpy(),
            n_states=grid.n_cells, n_actions=grid.n_actions,
        )  # fmt: skip
    return total


def timed(label: str, fn: Callable[[], T], rows: int, repeats: int = 3) -> T:
    """Run ``fn`` ``repeats`` times and print the fastest (the machine is shared: the minimum
    is the figure least disturbed by other load)."""
    best, out = math.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    print(f"  {label:44s} {best:6.2f} s  {rows / best / 1e6:5.2f} M rows/s  (best of {repeats})")
    return out  # type: ignore[return-value]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--rows", type=int, default=2_000_000)
    args = parser.parse_args()
    print_environment("fit_model passes: grid, counting (core.log_pass) vs a naive running total")
    print(f"# chunks of {CHUNK} rows generated into memory first; times are the passes alone")
    for kind in ("plant", "random"):
        chunks = list(source(args.rows, kind))
        print(f"{kind}: {args.rows} rows")
        grid = timed(
            "grid pass (fit_grid)", lambda c=chunks: fit_grid(SPEC.grid, lambda: iter(c)), args.rows
        )
        ours = timed(
            "counting pass, core.log_pass", lambda c=chunks, g=grid: tally(iter(c), g), args.rows
        )
        base = timed(
            "counting pass, baseline running total",
            lambda c=chunks, g=grid: naive_tally(iter(c), g),
            args.rows,
        )
        np.testing.assert_array_equal(ours.counts.count, base.count)
        print(f"  distinct (s, a, s') triples: {base.nnz}")
        del chunks
    rss = peak_rss_mib()
    print(f"peak RSS of the whole run {rss:.0f} MB (includes the chunks held in memory)")


if __name__ == "__main__":
    main()
