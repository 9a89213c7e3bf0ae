"""SigmaQ's candidates leave confounded cells (core.within_cell) to the operators."""

from __future__ import annotations

import numpy as np
import pytest

from core.improvement import guaranteed_improvements
from core.simulators import WetChicken, sample_batch, wet_chicken_behaviour

GAMMA = 0.95
_PI_B = wet_chicken_behaviour(0.1)
# One family at a time: Π≤b-SPIBB, its pessimistic-model twin, Approx-Soft-SPIBB (which
# deploys on this log only without the unseen-successor allowance).
_FAMILIES = {
    "pi-leq-b-spibb": {"thresholds": (1, 5, 20), "pessimistic_thresholds": ()},
    "pessimistic-spibb": {"thresholds": (), "pessimistic_thresholds": (1, 5)},
    "approx-soft-spibb": {
        "thresholds": (),
        "pessimistic_thresholds": (),
        "epsilons": (1.0,),
        "pessimism": 0.0,
    },
}


@pytest.fixture(scope="module")
def batch():
    return sample_batch(WetChicken(), _PI_B, steps=2000, rng=np.random.default_rng(4))


def _solve(batch, **kwargs):
    (result,) = guaranteed_improvements(
        batch, gamma=GAMMA, xis=[0.0], behaviour=_PI_B, bootstrap=2, **kwargs
    )
    return result


def test_no_confounded_cell_changes_nothing(batch) -> None:
    plain = _solve(batch)
    none = _solve(batch, confounded=np.zeros(batch.n_states, dtype=bool))
    np.testing.assert_array_equal(plain.policy, none.policy)
    assert plain.guaranteed == none.guaranteed


@pytest.mark.parametrize("family", sorted(_FAMILIES))
def test_every_family_keeps_the_operators_in_confounded_cells(batch, family) -> None:
    free = _solve(batch, **_FAMILIES[family])
    assert free.verdict == "deploy"
    changed = np.flatnonzero(~free.deferred)
    assert changed.size >= 4
    held = np.zeros(batch.n_states, dtype=bool)
    held[changed[::2]] = True  # hold half of the cells the free answer changes
    kept = _solve(batch, confounded=held, **_FAMILIES[family])
    assert kept.deferred[held].all()
    # The other cells may still change: holding some cells is not holding all.
    assert not kept.deferred.all()
