"""Fitting a partitioned dataset: count each partition on its own, then merge exactly.

A dataset is partitioned when it has appended parts (:mod:`service.parts`) or was registered
from files on shared storage (:mod:`service.register`). Its fit runs
:func:`core.partitions.fit_partitions` over the partition files, read with the dataset's spec:
one pass over all of them fits the grid, then :func:`core.partitions.count_partition` runs
once per partition through the mapper of :mod:`service.dask_partitions` (on a Dask worker,
one task per partition on the cluster; elsewhere one after the other). The merged counts
equal those of the concatenated partitions (counts add; see docs/decisions.md).

A single-file dataset keeps the fit from its canonical table (:func:`service.tasks`), as before.
"""

from __future__ import annotations

from pathlib import Path

from core.errors import LogReadError
from core.fitted import FittedModel
from core.partitions import fit_partitions
from core.stages import GRID
from service.artifact_store import ArtifactStore
from service.artifacts import SOURCE, part_key, resource_key
from service.dask_partitions import partition_map
from service.documents import DatasetRequest, ModelRequest
from service.errors import Conflict, NotFound
from service.job_context import Progress, WorkerContext
from service.store import PartRow, ResourceRow, Store

__all__ = ["fit_partitioned", "fitted_parts", "part_paths", "partition_paths"]


def part_paths(artifacts: ArtifactStore, dataset: ResourceRow, parts: list[PartRow]) -> list[str]:
    """Local files of ``dataset``'s first upload and of ``parts``, in that order.

    On a remote store they are the read cache's copies in this process's data directory, so
    Dask workers that count them must share it (docs/decisions.md, "Every artifact through
    the store ...").
    """
    keys = [resource_key("dataset", dataset.id, SOURCE)]
    keys += [part_key(dataset.id, p.job_id, SOURCE) for p in parts]
    return [str(artifacts.local_path(k)) for k in keys]


def fitted_parts(store: Store, dataset: ResourceRow) -> tuple[list[int], int]:
    """The partitions a model of ready ``dataset`` accepted now is fitted on, and their rows.

    Every partition ready now: the first upload and the ready appended parts, or every file
    of a registered dataset. Parts still being parsed, or failed, are not in it.
    """
    registered = DatasetRequest.read(dataset.request).paths
    rows = int((dataset.summary or {}).get("rows", 0))
    if registered is not None:
        return list(range(len(registered))), rows
    ready = [p for p in store.list_parts(dataset.id) if p.status == "ready"]
    rows += sum(int((p.summary or {}).get("rows", 0)) for p in ready)
    return [0, *(p.number for p in ready)], rows


def partition_paths(context: WorkerContext, request: ModelRequest) -> list[str] | None:
    """The partition files the model is fitted on, in order; None for a single-file fit.

    Raises:
        NotFound: The dataset was deleted before the fit ran.
        Conflict: A registered file changed (size or mtime) since its registration.
    """
    store = Store(context.db_path)
    dataset = store.get("dataset", request.dataset_id)
    if dataset is None:
        msg = f"dataset {request.dataset_id!r} was deleted before the fit ran"
        raise NotFound(msg)
    document = DatasetRequest.read(dataset.request)
    registered = document.paths
    if registered is not None:
        numbers = request.parts if request.parts is not None else range(len(registered))
        if document.stamps is not None:
            for n in numbers:
                _unchanged(registered[n], document.stamps[n])
        return [registered[n] for n in numbers]
    if request.parts is None or request.parts == [0]:
        return None
    by_number = {p.number: p for p in store.list_parts(dataset.id)}
    return part_paths(context.artifacts, dataset, [by_number[n] for n in request.parts if n])


def _unchanged(path: str, stamp: tuple[int, int]) -> None:
    """Raise :class:`Conflict` if the registered file is not as it was at registration."""
    try:
        st = Path(path).stat()
        now: tuple[int, int] | None = (st.st_size, st.st_mtime_ns)
    except OSError:
        now = None
    if now != tuple(stamp):
        found = "is gone" if now is None else "was changed"
        msg = (
            f"the registered file {path!r} {found} since the dataset was registered, so its "
            "summary no longer describes it; register the files again for a new dataset"
        )
        raise Conflict(msg, file=path)


def fit_partitioned(
    context: WorkerContext, paths: list[str], request: ModelRequest, progress: Progress | None
) -> FittedModel:
    """Fit the model of ``request`` on the partition files ``paths`` (counted per partition).

    Raises:
        LogReadError: A partition cannot be read (an appended part named by its number, not
            by its server-side path).
    """
    if progress is not None:
        progress.stage(GRID)
    try:
        return fit_partitions(
            paths,
            request.log,
            request.grid,
            request.estimator,
            mapper=partition_map(progress),
            max_cells=context.max_cells,
        )
    except LogReadError as err:
        numbers = request.parts if request.parts is not None else list(range(len(paths)))
        raise _scrubbed(err, context.data_dir, dict(zip(paths, numbers, strict=True))) from None


def _scrubbed(err: LogReadError, data_dir: Path, numbers: dict[str, int]) -> LogReadError:
    """The error with the data directory's paths replaced by the parts' numbers."""
    names = {
        path: f"part {n} of the dataset"
        for path, n in numbers.items()
        if Path(path).is_relative_to(data_dir)
    }
    message = err.message
    for path, name in names.items():
        message = message.replace(path, name)
    fields = {k: names.get(v, v) if isinstance(v, str) else v for k, v in err.fields.items()}
    return type(err)(message, **fields)
