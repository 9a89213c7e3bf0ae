"""The policy-evaluation systems: which solver is chosen, and that each solves the system."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import scipy.sparse as sp

from core.improvement._linear import PolicySystem, direct_pays


def _grid_walk(side: int, dims: int, rng: np.random.Generator) -> sp.csr_array:
    """A random walk on a ``side^dims`` grid: each cell moves to itself or a neighbour."""
    shape = (side,) * dims
    n = side**dims
    rows, cols = [], []
    for cell in range(n):
        here = np.array(np.unravel_index(cell, shape))
        for step in itertools.product((-1, 0, 1), repeat=dims):
            if rng.random() < 0.3 or not any(step):
                there = np.clip(here + np.array(step), 0, side - 1)
                rows.append(cell)
                cols.append(int(np.ravel_multi_index(tuple(there), shape)))
    weights = rng.random(len(rows))
    m = sp.csr_array((weights, (rows, cols)), shape=(n, n))
    m.sum_duplicates()
    return sp.csr_array(sp.diags_array(0.98 / m.sum(axis=1)) @ m)  # substochastic rows


def _chain(n: int) -> sp.csr_array:
    """Stay, step left or step right along a line."""
    i = np.arange(n)
    rows = np.concatenate([i, i[1:], i[:-1]])
    cols = np.concatenate([i, i[:-1], i[1:]])
    return sp.csr_array((np.full(rows.size, 0.3), (rows, cols)), shape=(n, n))


def test_the_lu_is_chosen_on_a_chain_and_bicgstab_on_a_four_dimensional_grid():
    assert direct_pays(_chain(5_000), 0.95)
    assert direct_pays(_chain(5_000), 0.99)
    walk = _grid_walk(8, 4, np.random.default_rng(0))
    assert not direct_pays(walk, 0.95)
    assert not direct_pays(walk, 0.99)


@pytest.mark.parametrize("gamma", [0.95, 0.99])
@pytest.mark.parametrize("transpose", [False, True])
def test_every_solver_solves_the_system_of_a_grid_walk(monkeypatch, gamma, transpose):
    rng = np.random.default_rng(1)
    walk = _grid_walk(5, 4, rng)  # 625 cells
    n = walk.shape[0]
    # A rank-one part as a Dirichlet prior over all cells has (u cᵀ, rows stay substochastic).
    u, c = np.full(n, 0.01), np.full(n, 1.0 / n)
    b = rng.normal(size=n)
    a = np.eye(n) - gamma * (walk.toarray() + np.outer(u, c))
    exact = np.linalg.solve(a.T if transpose else a, b)
    monkeypatch.setattr("core.improvement._linear._DENSE_MAX_STATES", n)
    dense = PolicySystem(walk, u, c, gamma, direct=True)
    monkeypatch.setattr("core.improvement._linear._DENSE_MAX_STATES", 10)
    lu = PolicySystem(walk, u, c, gamma, direct=True)
    iterative = PolicySystem(walk, u, c, gamma, direct=False)
    assert dense.dense is not None
    assert lu.lu is not None
    assert iterative.lu is None
    assert iterative.dense is None
    for system in (dense, lu, iterative):
        x = system.solve(b, transpose=transpose)
        np.testing.assert_allclose(x, exact, rtol=0, atol=1e-9 * np.abs(exact).max())
