"""The registry of reference improvement methods, by the names the benchmarks use.

Every entry has the signature ``(batch, *, gamma, behaviour=None, **params) -> Improvement``
and ignores parameters it does not take, so that a benchmark can pass one parameter set to
all. ``"lower-spibb"`` is Scholl et al.'s (2022) name for Π≤b-SPIBB.
"""

from __future__ import annotations

from collections.abc import Callable

from core.improvement._batch import Improvement
from core.improvement.soft_spibb import approx_soft_spibb
from core.improvement.spibb import basic_rl, pi_b_spibb, pi_leq_b_spibb, ramdp

__all__ = ["REFERENCE_METHODS", "ImprovementMethod"]

#: ``(batch, *, gamma, behaviour=None, **params) -> Improvement``.
ImprovementMethod = Callable[..., Improvement]

REFERENCE_METHODS: dict[str, ImprovementMethod] = {
    "basic-rl": basic_rl,
    "pi-b-spibb": pi_b_spibb,
    "pi-leq-b-spibb": pi_leq_b_spibb,
    "lower-spibb": pi_leq_b_spibb,
    "soft-spibb": approx_soft_spibb,
    "ramdp": ramdp,
}
