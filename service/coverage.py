"""Per-cell observation counts of a fitted model (``GET /v1/models/{id}/coverage``)."""

from __future__ import annotations

import functools

from core.pipeline import FittedModel
from service import catalog
from service.artifact_store import ArtifactStore
from service.deps import Page
from service.schemas import CellCoverage, CellsCoverage
from service.store import Store
from service.tasks import load_model

__all__ = ["model_coverage"]


# Stored models never change and ids are never reused: keep a few parsed ones for paging.
@functools.lru_cache(maxsize=4)
def _model(artifacts: ArtifactStore, model_id: str) -> FittedModel:
    return load_model(artifacts, model_id)


def model_coverage(
    store: Store, artifacts: ArtifactStore, model_id: str, page: Page
) -> CellsCoverage:
    """A page of cells with their visits per action, in cell-id order."""
    catalog.require_ready(store, "model", model_id, purpose="to read its coverage")
    model = _model(artifacts, model_id)
    grid, pairs = model.grid, model.coverage.pair_visits
    cells = range(page.offset, min(page.offset + page.limit, grid.n_cells))
    data = [
        CellCoverage(
            cell=c,
            index=list(grid.cell_index(c)),
            bounds=grid.bounds(c),
            visits=int(pairs[c].sum()),
            action_visits=[int(v) for v in pairs[c]],
        )
        for c in cells
    ]
    return CellsCoverage(data=data, count=grid.n_cells)
