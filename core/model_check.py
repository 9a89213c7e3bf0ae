"""Does the grid model predict what the plant actually did? The check in every report.

The fitted model predicts the value of the *behaviour* policy (the operators' action
frequencies per cell) from the episodes' start cells, with its statistical σ (full-matrix
evaluation where the size allows). The log shows what that policy actually earned: the
discounted returns of its episodes. If the two disagree beyond the uncertainty, the model is
wrong about today's operation — usually because the grid is too coarse for the dynamics to be
Markov on it (a hidden or under-resolved state variable) — and its promises about a new
policy deserve no trust either.

The test (decided here; the paper has none):
    Let ``Ḡ`` be the mean observed return over the checked episodes, ``se`` its standard
    error (sample standard deviation / √n), ``V̂ ± σ`` the model's value of the behaviour
    policy for the empirical distribution of those episodes' start cells. The model fails
    when ``|Ḡ − V̂| > Z_CRITICAL · sqrt(σ² + se²) + tail``. ``σ`` and ``se`` are treated as
    independent (they are not quite: in-sample both come from the same data; a hold-out
    makes them independent).

Truncated episodes: an observed return is a finite sum ``Σ_{t<T} γ^t r_t`` while the model's
value is the infinite-horizon one. Only episodes that ended in a terminal state (complete
returns) or are long enough that ``γ^T ≤ TAIL_WEIGHT`` are checked, and the worst-case
missing tail, the mean of ``γ^T · max|r| / (1 − γ)`` over the truncated ones (``max|r|`` the
largest observed reward magnitude), is added to the tolerance as ``tail``. Shorter episodes
are left out and counted.

Episodes are the log's (see :mod:`core.table`): their rows must be consecutive steps. An
explicit-transitions log of scattered operating points has no trajectories, and its check is
as meaningless as its "episodes"; such a log normally has no episode column and then forms a
single episode, for which the check reports itself not applicable.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.log_pass import Episodes
from core.solvers import Evaluation

__all__ = ["MIN_EPISODES", "TAIL_WEIGHT", "Z_CRITICAL", "ModelCheck", "check_model"]

Z_CRITICAL = 3.0
"""Tolerance in combined standard deviations: a false alarm rate of about 0.3 % under the
normal reading, so that a failure is a real signal and not noise."""

TAIL_WEIGHT = 0.01
"""A truncated episode is checked only if its unobserved tail weighs ``γ^T ≤ 1 %``."""

MIN_EPISODES = 2
"""The standard error of the observed mean needs at least two episodes."""


@dataclass(frozen=True)
class ModelCheck:
    """The outcome of :func:`check_model`.

    Attributes:
        applicable: Whether enough suitable episodes exist to run the test.
        passed: ``None`` when not applicable, else whether the model agrees with the log.
        sample: ``"held-out"`` (episodes left out of the fit) or ``"in-sample"``.
        episodes: Episodes checked.
        skipped_short: Truncated episodes too short to check (``γ^T > TAIL_WEIGHT``).
        observed_mean: ``Ḡ``, mean observed discounted return (``None`` if not applicable).
        observed_se: Its standard error.
        predicted: ``V̂``, the model's value of the behaviour policy from those start cells.
        predicted_sigma: Its statistical σ.
        tail: The truncation allowance added to the tolerance.
        z: ``(Ḡ − V̂) / sqrt(σ² + se²)`` (``None`` when undefined).
        method: Evaluation method used for ``V̂``/``σ`` (``"full"`` or ``"diagonal"``;
            ``None`` when not applicable).
        description: The test in words, with its figures.
    """

    applicable: bool
    passed: bool | None
    sample: str
    episodes: int
    skipped_short: int
    observed_mean: float | None
    observed_se: float | None
    predicted: float | None
    predicted_sigma: float | None
    tail: float | None
    z: float | None
    method: str | None
    description: str


def check_model(
    behaviour_value: Callable[[NDArray[np.float64]], Evaluation],
    episodes: Episodes,
    *,
    n_states: int,
    gamma: float,
) -> ModelCheck:
    """Compare the model's value of the behaviour policy with the log's observed returns.

    Args:
        behaviour_value: ``behaviour_value(d0)`` evaluates the behaviour policy on the fitted
            model from the start distribution ``d0`` (shape ``(S,)``), the same way as the
            report's other figures.
        episodes: The log's episodes (held-out ones are used if there are any, else all).
        n_states: Number of grid cells S.
        gamma: Discount γ of the solve.

    Returns:
        The check; see the module docstring for the test.
    """
    held = episodes.held_out
    sample = "held-out" if held.any() else "in-sample"
    base = held if held.any() else np.ones_like(held)
    chosen = base & (episodes.start_cell >= 0) & (episodes.lengths > 0)
    weight = gamma ** episodes.lengths.astype(np.float64)
    complete = episodes.terminated | (weight <= TAIL_WEIGHT)
    use = chosen & complete
    skipped = int((chosen & ~complete).sum())
    n = int(use.sum())
    if n < MIN_EPISODES:
        text = (
            f"not applicable: {n} {sample} episode(s) with a complete return or γ^T ≤ "
            f"{TAIL_WEIGHT:g} (need {MIN_EPISODES}); {skipped} shorter episode(s) skipped"
        )
        return ModelCheck(
            False, None, sample, n, skipped, None, None, None, None, None, None, None, text
        )
    returns = episodes.returns(gamma)[use]
    mean = float(returns.mean())
    se = float(returns.std(ddof=1) / math.sqrt(n))
    ev = behaviour_value(np.bincount(episodes.start_cell[use], minlength=n_states) / n)
    r_max = float(np.abs(episodes.rewards).max()) if episodes.rewards.size else 0.0
    truncated = use & ~episodes.terminated
    tail = float((weight * truncated).sum() / n * r_max / (1.0 - gamma))
    spread = math.sqrt(ev.start_sigma**2 + se**2)
    diff = mean - ev.start_expected
    z = diff / spread if spread > 0 else None
    passed = abs(diff) <= Z_CRITICAL * spread + tail
    verdict = "agrees with" if passed else "DISAGREES with"
    text = (
        f"the model {verdict} the log: observed mean discounted return {mean:.6g} ± {se:.3g} "
        f"(s.e., {n} {sample} episodes) vs the model's value of the behaviour policy "
        f"{ev.start_expected:.6g} ± {ev.start_sigma:.3g} ({ev.method} evaluation) from the same "
        f"start cells; test |difference| ≤ {Z_CRITICAL:g}·sqrt(σ² + s.e.²) + truncation "
        f"allowance {tail:.3g}"
    )
    if not passed:
        text += "; a grid too coarse to be Markov (a hidden state variable) is the usual cause"
    return ModelCheck(
        True,
        passed,
        sample,
        n,
        skipped,
        mean,
        se,
        float(ev.start_expected),
        float(ev.start_sigma),
        tail,
        z,
        ev.method,
        text,
    )
