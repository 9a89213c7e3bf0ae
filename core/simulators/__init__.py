"""The paper's benchmark MDPs as simulators with their exact models.

* :class:`Bandit`: the one-state bandit of Fig. 2 (left).
* :class:`TwoStateMDP`: the two-state class of §8.1 (Table 1), with the data of eqs. (32)–(34)
  in :func:`table1_transitions`.
* :class:`RiverSwim` and :class:`Trap`: the exploration benchmarks of §8.2 (Table 2).
* Safe policy improvement (issue 11): :class:`WetChicken` with :func:`wet_chicken_behaviour`,
  the SPIBB maze :class:`SpibbGridworld` with :func:`spibb_gridworld_behaviour`, and
  :class:`Garnet` random MDPs; episodic ones derive from :class:`EpisodicTabularSimulator`.
  :func:`sample_batch` logs a policy as a :class:`~core.improvement.Batch`;
  :func:`exact_value` and :func:`optimal_policy` solve the true model directly;
  :func:`transition_log`, :func:`transition_log_spec` and :func:`deployed_policy` run a
  benchmark through the pipeline as a plant's CSV and map the report back.

All implement :class:`Simulator`: sampling with an injected :class:`numpy.random.Generator`
and the exact dense model for exact evaluation.
"""

from core.simulators._episodic import EpisodicTabularSimulator
from core.simulators._protocol import Simulator
from core.simulators.bandit import Bandit
from core.simulators.exact import exact_value, optimal_policy
from core.simulators.garnet import Garnet
from core.simulators.riverswim import RiverSwim
from core.simulators.rollout import sample_batch
from core.simulators.spibb_gridworld import SpibbGridworld, spibb_gridworld_behaviour
from core.simulators.transition_log import deployed_policy, transition_log, transition_log_spec
from core.simulators.trap import Trap
from core.simulators.two_state import TwoStateMDP, table1_transitions
from core.simulators.wet_chicken import WetChicken, wet_chicken_behaviour

__all__ = [
    "Bandit",
    "EpisodicTabularSimulator",
    "Garnet",
    "RiverSwim",
    "Simulator",
    "SpibbGridworld",
    "Trap",
    "TwoStateMDP",
    "WetChicken",
    "deployed_policy",
    "exact_value",
    "optimal_policy",
    "sample_batch",
    "spibb_gridworld_behaviour",
    "table1_transitions",
    "transition_log",
    "transition_log_spec",
    "wet_chicken_behaviour",
]
