"""Counting a partitioned log: one process vs a Dask LocalCluster mapping ``count_partition``.

Generates the partitions once under ``--dir`` (kept for the next run: a manifest names the
rows, partitions and format), then times three runs over the same files, each ending in
``merge``: a plain loop in this process, Dask with 1 worker and Dask with 2 workers (worker
processes, 1 thread each, ``WORKER_CONFIG``; the cluster's start-up is timed apart), through
the mapper a partitioned fit uses on a cluster (``service.dask_sweep.DaskSweep``). Prints
the per-partition cost, the scheduler overhead per task (Dask at 1 worker minus the loop,
per partition, and an empty-task round trip), the speed-ups, and whether the merged counts
are equal bit for bit.

    .venv/bin/python bench/partitioned_count.py --rows 10000000 --partitions 64

Needs ``dask[distributed]`` in the venv (the ``dask`` or the test extra).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench._common import print_environment
from core.counts import TransitionCounts
from core.grid import Dimension, Grid
from core.log_pass import Tally
from core.partitions import PartitionCounts, count_partition, merge
from core.spec import LogSpec

EPISODE_ROWS = 100  # mean episode length; partitions are cut at episode boundaries


def grid() -> Grid:
    """A 12 × 12 × 3-action grid with fixed edges (no grid pass: the count is what is timed)."""
    edges = np.linspace(-3.0, 3.0, 13)
    return Grid(
        (Dimension("x", "edges", edges), Dimension("v", "edges", edges)),
        Dimension("action", "discrete", np.array([0.0, 1.0, 2.0])),
    )


def spec(fmt: str) -> LogSpec:
    return LogSpec(
        format=fmt,
        state=["x", "v"],
        action="a",
        reward="r",
        episode="run",
        terminated="term",
    )


def generate(directory: Path, rows: int, partitions: int, fmt: str) -> list[Path]:
    """Write the partitions unless the manifest says they are there; return their paths."""
    manifest = directory / "manifest.json"
    want = {"rows": rows, "partitions": partitions, "format": fmt, "episode_rows": EPISODE_ROWS}
    paths = [directory / f"part-{i:04d}.{fmt}" for i in range(partitions)]
    if manifest.exists() and json.loads(manifest.read_text()) == want:
        return paths
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    per = rows // partitions
    first_run = 0
    for i, path in enumerate(paths):
        n = per + (1 if i < rows % partitions else 0)
        # Episode lengths summing to n exactly, so each file holds whole episodes.
        cuts = np.sort(
            rng.choice(np.arange(1, n), size=max(n // EPISODE_ROWS - 1, 0), replace=False)
        )
        starts = np.concatenate([[0], cuts])
        run = np.repeat(np.arange(starts.size), np.diff(np.append(starts, n))) + first_run
        first_run += starts.size
        last = np.append(run[1:] != run[:-1], True)
        x = np.cumsum(rng.normal(0.0, 0.1, n)).clip(-3.5, 3.5)
        table = pa.table(
            {
                "run": run,
                "x": x,
                "v": rng.normal(0.0, 1.0, n),
                "a": rng.integers(0, 3, n).astype(np.float64),
                "r": rng.normal(0.0, 1.0, n),
                "term": last & (rng.random(n) < 0.5),
            }
        )
        if fmt == "parquet":
            pq.write_table(table, path)
        else:
            pacsv.write_csv(table, path)
    manifest.write_text(json.dumps(want))
    return paths


def counts_equal(a: TransitionCounts, b: TransitionCounts) -> bool:
    fields = ("indptr", "indices", "count", "reward_sum", "reward_m2")
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in fields)


def timed_count(path: str, log: LogSpec, g: Grid) -> tuple[PartitionCounts, float, float]:
    """``count_partition`` with the task's own wall and CPU time (s), measured where it runs."""
    c0, t0 = time.process_time(), time.perf_counter()
    out = count_partition(path, log, g, keep_steps=False)
    return out, time.perf_counter() - t0, time.process_time() - c0


def noop(i: int) -> int:
    return i


def warm() -> None:
    """Import what a task needs, so the first task does not pay for the imports."""
    import core.partitions  # noqa: F401


def run_dask(
    paths: list[str], log: LogSpec, g: Grid, workers: int
) -> tuple[Tally, float, float, float, list[tuple[float, float]]]:
    """(merged tally, wall s of map+gather+merge, cluster start-up s, empty-task s per task,
    each task's own (wall, CPU) s)."""
    import dask
    from dask.distributed import Client, LocalCluster

    from service.dask_sweep import DaskSweep
    from service.dask_worker import WORKER_CONFIG

    dask.config.set(WORKER_CONFIG)
    t0 = time.perf_counter()
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
        ) as cluster,
        Client(cluster) as client,
    ):
        client.wait_for_workers(workers)
        startup = time.perf_counter() - t0
        client.run(warm)
        client.gather(client.map(noop, range(8), pure=False))  # warm the connections
        t1 = time.perf_counter()
        client.gather(client.map(noop, range(len(paths)), pure=False))
        empty = (time.perf_counter() - t1) / len(paths)
        t2 = time.perf_counter()
        # The product's mapper (a partitioned fit on Dask): results are fetched as each task
        # ends, while the others still count; a gather at the end would serialise the
        # transfer of every partition's episode records after the last count.
        results = DaskSweep(client)(
            timed_count, paths, {"log": log, "g": g}, lambda i, r: None, lambda: None
        )
        merged = merge([r[0] for r in results])
        wall = time.perf_counter() - t2
    return merged, wall, startup, empty, [(r[1], r[2]) for r in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rows", type=int, default=10_000_000)
    parser.add_argument("--partitions", type=int, default=64)
    parser.add_argument("--format", choices=["parquet", "csv"], default="parquet")
    parser.add_argument("--dir", type=Path, default=Path("/tmp/sigmaq-partitions"))
    args = parser.parse_args()
    print_environment("partitioned counting: one process vs Dask LocalCluster")
    directory = args.dir / f"{args.format}-{args.rows}-{args.partitions}"
    t0 = time.perf_counter()
    paths = [str(p) for p in generate(directory, args.rows, args.partitions, args.format)]
    size = sum(Path(p).stat().st_size for p in paths)
    print(
        f"{args.rows:,} rows in {args.partitions} {args.format} partitions under {directory}: "
        f"{size / 2**20:.0f} MiB (ready in {time.perf_counter() - t0:.1f} s)"
    )
    log, g = spec(args.format), grid()

    t1 = time.perf_counter()
    results = [timed_count(p, log, g) for p in paths]
    single = merge([r[0] for r in results])
    one = time.perf_counter() - t1
    task_wall = sum(r[1] for r in results) / len(paths)
    task_cpu = sum(r[2] for r in results) / len(paths)
    print(
        f"one process: {one:.2f} s, {args.rows / one / 1e6:.2f} M rows/s; per partition "
        f"{task_wall * 1e3:.0f} ms wall, {task_cpu * 1e3:.0f} ms CPU; merge "
        f"{(one - task_wall * len(paths)) * 1e3:.0f} ms; {single.counts.n_transitions:,} "
        f"transitions, nnz {single.counts.nnz}"
    )
    walls = {}
    for workers in (1, 2):
        merged, wall, startup, empty, tasks = run_dask(paths, log, g, workers)
        walls[workers] = wall
        equal = counts_equal(merged.counts, single.counts)
        inside = sum(w for w, _ in tasks)
        cpu = sum(c for _, c in tasks) / len(tasks)
        # What the cluster adds beyond the tasks' own time, spread over the workers.
        overhead = (wall - inside / workers) / len(paths)
        print(
            f"dask {workers} worker(s): {wall:.2f} s (cluster start {startup:.1f} s, not "
            f"included); speed-up {one / wall:.2f}x; per task {inside / len(tasks) * 1e3:.0f} ms "
            f"wall, {cpu * 1e3:.0f} ms CPU inside the task; overhead {overhead * 1e3:.1f} ms/task "
            f"= {overhead * len(paths) / wall * 100:.1f} % of the run; empty task "
            f"{empty * 1e3:.2f} ms; counts equal bit for bit: {equal}"
        )
        assert equal, "the Dask merge differs from the one-process merge"
    print(f"2 workers vs 1 worker: {walls[1] / walls[2]:.2f}x")


if __name__ == "__main__":
    main()
