"""core.simulators.transition_log: a benchmark's log as a plant's CSV, read back by the pipeline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from core.logs import read_log
from core.simulators import (
    SpibbGridworld,
    WetChicken,
    sample_batch,
    spibb_gridworld_behaviour,
    transition_log,
    transition_log_spec,
    wet_chicken_behaviour,
)


def test_a_continuing_trajectory_is_one_episode_truncated_at_its_end() -> None:
    batch = sample_batch(
        WetChicken(), wet_chicken_behaviour(0.1), steps=40, rng=np.random.default_rng(0)
    )
    log = transition_log(batch)
    assert list(log["step"]) == list(range(40))
    assert log["episode"].nunique() == 1
    assert list(log["truncated"]) == [False] * 39 + [True]
    assert not log["terminated"].any()


def test_episodes_end_terminated_or_truncated_and_read_back_unchanged(tmp_path: Path) -> None:
    sim = SpibbGridworld()
    batch = sample_batch(
        sim,
        spibb_gridworld_behaviour(),
        episodes=30,
        rng=np.random.default_rng(1),
        max_episode_steps=20,
    )
    log = transition_log(batch)
    ends = log.groupby("episode").tail(1)
    assert (ends["terminated"] ^ ends["truncated"]).all()
    assert ends["truncated"].sum() > 0
    assert ends["terminated"].sum() > 0
    inner = log.drop(index=ends.index)
    assert not (inner["terminated"] | inner["truncated"]).any()
    path = tmp_path / "log.csv"
    log.to_csv(path, index=False)
    spec = transition_log_spec(sim.n_states, {"xi": 1.0, "gamma": 0.95})
    read = pd.concat(list(read_log(path, spec.log)), ignore_index=True)
    assert len(read) == batch.n_transitions
    np.testing.assert_array_equal(read["s.s"].to_numpy(), batch.state)
    np.testing.assert_array_equal(read["ns.s"].to_numpy(), batch.next_state)
    np.testing.assert_array_equal(read["action"].to_numpy(), batch.action)
    np.testing.assert_array_equal(read["terminated"].to_numpy(), batch.terminated)
