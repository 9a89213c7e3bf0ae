"""The paper's benchmark MDPs as simulators with their exact models.

* :class:`Bandit`: the one-state bandit of Fig. 2 (left).
* :class:`TwoStateMDP`: the two-state class of §8.1 (Table 1), with the data of eqs. (32)–(34)
  in :func:`table1_transitions`.
* :class:`RiverSwim` and :class:`Trap`: the exploration benchmarks of §8.2 (Table 2).

All implement :class:`Simulator`: sampling with an injected :class:`numpy.random.Generator`
and the exact dense model for exact evaluation.
"""

from core.simulators._protocol import Simulator
from core.simulators.bandit import Bandit
from core.simulators.riverswim import RiverSwim
from core.simulators.trap import Trap
from core.simulators.two_state import TwoStateMDP, table1_transitions

__all__ = ["Bandit", "RiverSwim", "Simulator", "Trap", "TwoStateMDP", "table1_transitions"]
