"""The within-cell test through the pipeline, on the tank whose operators switch inside cells.

The tank's operators switch the valve at levels 0.92 and 1.08 (core.simulators.tank), inside
the level bins [0.8, 1.0) and [1.0, 1.2) of this grid; nowhere else do they look at the
position within a cell. Before the test, the 30-run log below made SigmaQ deploy a policy
that lost to the operators in closed loop (bench/tank_confounding.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from core.fitted import FittedModel, fit_model
from core.logs import read_log
from core.pipeline import solve_model
from core.simulators.tank import Tank, pipeline_spec
from core.spec import PipelineSpec
from tests.core._stored import stored_parts

SWITCHING_BINS = {3, 4}
"""The level bins holding the operators' switching levels."""


@pytest.fixture(scope="module")
def fitted(tmp_path_factory: pytest.TempPathFactory) -> tuple[PipelineSpec, FittedModel]:
    spec = PipelineSpec.model_validate(pipeline_spec([1.0]))
    rng = np.random.default_rng([30, 0])
    path = tmp_path_factory.mktemp("tank") / "tank.csv"
    pd.concat([Tank().run(rng, r) for r in range(30)], ignore_index=True).to_csv(path, index=False)
    model = fit_model(lambda: read_log(path, spec.log), spec.log, spec.grid, spec.estimator)
    return spec, model


def test_the_cells_flagged_are_those_where_the_operators_switch(
    fitted: tuple[PipelineSpec, FittedModel],
) -> None:
    _, model = fitted
    flagged = np.flatnonzero(model.confounded_cells())
    bins = {model.grid.cell_index(int(c))[0] for c in flagged}
    assert flagged.size >= 10
    assert bins <= SWITCHING_BINS


def test_sigmaq_leaves_the_flagged_cells_to_the_operators_and_says_so(
    fitted: tuple[PipelineSpec, FittedModel],
) -> None:
    spec, model = fitted
    flagged = [int(c) for c in np.flatnonzero(model.confounded_cells())]
    (solution,) = solve_model(model, spec.solve).solutions
    imp = solution.improvement
    assert imp.confounded_cells == flagged
    assert all(solution.cells[c].deferred for c in flagged)
    assert f"{len(flagged)} cells are left to the operators" in imp.verdict_reason
    # The losing deploy of this log is gone (it was a deploy at ξ = 1 before the test).
    assert imp.verdict != "deploy"


def test_the_positions_survive_npz_and_json(fitted: tuple[PipelineSpec, FittedModel]) -> None:
    _, model = fitted
    arrays, metadata = stored_parts(model)
    back = FittedModel.from_parts(arrays, metadata)
    np.testing.assert_array_equal(back.confounded_cells(), model.confounded_cells())
    for name in [k for k in arrays if k.startswith("positions.")]:
        del arrays[name]  # a model stored before the positions were kept
    older = FittedModel.from_parts(arrays, metadata)
    assert not older.confounded_cells().any()
