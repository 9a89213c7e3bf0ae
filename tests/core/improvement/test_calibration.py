"""Frequentist calibration of SigmaQ's guarantee on small random MDPs with known truth.

For each of a few hundred data sets drawn from a random MDP, the true improvement of the
recommended policy (deferred cells run by the true behaviour policy) is compared with the
reported guaranteed ΔV at ξ = 1 and 2: it may fall below in at most ``1 − Φ(ξ)`` of the runs
plus two standard errors; of the runs that say ``deploy``, at most 5 % (+2 s.e.) may be worse
than the operators.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from core.improvement._guaranteed import guaranteed_improvements
from tests.core.improvement._random_mdp import random_mdp

_XIS = (1.0, 2.0)


def _allowed(rate: float, runs: int) -> float:
    """``rate`` plus two standard errors of a proportion over ``runs`` runs."""
    return rate + 2.0 * math.sqrt(rate * (1.0 - rate) / runs)


@pytest.mark.parametrize(("episodes", "runs", "seed"), [(20, 100, 1), (100, 50, 2)])
def test_the_guarantee_and_the_deploy_verdict_are_calibrated(episodes, runs, seed):
    rng = np.random.default_rng(seed)
    below = dict.fromkeys(_XIS, 0)
    deploys = dict.fromkeys(_XIS, 0)
    worse = dict.fromkeys(_XIS, 0)
    for _ in range(runs):
        mdp = random_mdp(rng)
        batch = mdp.sample(rng, episodes, 30)
        results = guaranteed_improvements(batch, gamma=mdp.gamma, xis=list(_XIS), start=mdp.start)
        v_b = mdp.value(mdp.behaviour)
        for xi, result in zip(_XIS, results, strict=True):
            acting = np.where(result.deferred[:, None], mdp.behaviour, result.policy)
            true = mdp.value(acting) - v_b
            below[xi] += true < result.guaranteed - 1e-12
            if result.verdict == "deploy":
                deploys[xi] += 1
                worse[xi] += true < 0
    for xi in _XIS:
        assert below[xi] / runs <= _allowed(float(norm.sf(xi)), runs), (xi, below[xi])
        assert deploys[xi] > runs // 2  # the method is not vacuous
        assert worse[xi] / deploys[xi] <= _allowed(0.05, deploys[xi]), (xi, worse[xi])
