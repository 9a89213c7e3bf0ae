"""A partitioned dataset's fit on a Dask cluster: one counting task per partition, exact counts.

A LocalCluster of two worker processes runs the jobs (SIGMAQ_EXECUTOR=dask). The fit of a
dataset with appended parts, and of one registered from a glob, counts each partition in a task
of its own; the stored counts equal, exactly, those of ``fit_partitions`` run in this process
with the builtin ``map``, and a single-file dataset still fits from its table as before.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from distributed import Client, LocalCluster, get_task_stream
from fastapi.testclient import TestClient

from core.partitions import fit_partitions
from core.spec import EstimatorSpec, GridSpec, LogSpec
from service.artifact_store import ArtifactStore
from service.main import create_app
from service.tasks import load_model
from tests.service.conftest import ESTIMATOR, GRID, LOG_SPEC, chain_log, make_settings, upload
from tests.service.test_dask import cluster, dask_client
from tests.service.test_dataset_parts import appended, fit
from tests.service.test_registered_datasets import ready, register, split_by_episode

__all__ = ["cluster", "dask_client"]  # the two-worker LocalCluster of test_dask.py

CUTS = [2, 4, 6, 8, 10]
"""Episodes 0..11 of the chain log cut into six partitions."""


@pytest.fixture
def shared(tmp_path: Path) -> Path:
    root = tmp_path / "shared"
    root.mkdir()
    return root


@pytest.fixture
def api(cluster: LocalCluster, tmp_path: Path, shared: Path) -> Iterator[TestClient]:
    settings = make_settings(
        tmp_path / "data",
        executor="dask",
        dask_scheduler=cluster.scheduler_address,
        partition_roots=[shared],
        inline_bytes=1,
        inline_rows=1,
    )
    with TestClient(create_app(settings)) as client:
        yield client


def _in_process(paths: list[Path]) -> dict[str, Any]:
    """The model's arrays from fit_partitions in this process, one partition after the other."""
    model = fit_partitions(
        [str(p) for p in paths],
        LogSpec.model_validate(LOG_SPEC),
        GridSpec.model_validate(GRID),
        EstimatorSpec.model_validate(ESTIMATOR),
    )
    return model.to_arrays()


def _count_tasks(stream: Any) -> list[Any]:
    return [t for t in stream.data if str(t["key"]).startswith("count_partition-")]


def test_a_partitioned_fit_counts_each_partition_on_the_workers_exactly(
    api: TestClient, dask_client: Client, shared: Path, tmp_path: Path
) -> None:
    log = chain_log()
    pieces = split_by_episode(log, CUTS)
    files = []
    for i, piece in enumerate(pieces):
        files.append(shared / f"shift-{i}.csv")
        files[-1].write_text(piece)
    dataset = ready(api, upload(api, pieces[0]))
    for piece in pieces[1:]:
        dataset = appended(api, dataset["id"], piece)
    assert dataset["parts"]["ready"] == len(pieces)
    registered = ready(api, register(api, f"{shared}/shift-*.csv"))
    expected = _in_process(files)
    data_dir = tmp_path / "data"
    for target in (dataset, registered):
        with get_task_stream(dask_client) as stream:
            model = fit(api, target["id"])
        assert model["parts"] == list(range(len(pieces)))
        tasks = _count_tasks(stream)
        assert len(tasks) == len(pieces)
        # The counting ran on both workers, beside the fit job that waits for it.
        assert len({t["worker"] for t in tasks}) == 2
        stored = load_model(ArtifactStore(None, data_dir), model["id"]).to_arrays()
        assert stored.keys() == expected.keys()
        for name, values in expected.items():
            np.testing.assert_array_equal(stored[name], values, err_msg=name)
    # A single-file dataset still fits from its canonical table, in the job's one task.
    single = ready(api, upload(api, log))
    with get_task_stream(dask_client) as stream:
        whole = fit(api, single["id"])
    assert whole["parts"] == [0]
    assert _count_tasks(stream) == []
    counts = load_model(ArtifactStore(None, data_dir), whole["id"]).to_arrays()
    for name in ("counts.indptr", "counts.indices", "counts.count"):
        np.testing.assert_array_equal(counts[name], expected[name], err_msg=name)
