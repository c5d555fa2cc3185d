"""``benchmarks/runners/channel_probe.py`` on a saved team: both message modes, every sender, the modes not swapped."""

import numpy as np
import pytest
from helpers import benchmark_module

from sb3_fdmarl import FDMARL
from sb3_fdmarl.envs.registry import make


@pytest.fixture(scope="module")
def channel_probe():
    with benchmark_module("runners.channel_probe") as module:
        yield module


def test_probe_of_a_saved_team_reports_both_modes_for_every_sender(channel_probe, tmp_path):
    team = FDMARL("MlpCommPolicy", lambda: make("grid_meet_v1-8x8"), n_envs=2, seed=3, agent_kwargs=dict(n_steps=4))
    team.learn(64)
    team.save(tmp_path / "team")
    result = channel_probe.probe_team(str(tmp_path / "team"), "grid_meet_v1-8x8", n_episodes=4)
    assert result["seed"] == 3 and result["num_timesteps"] == team.num_timesteps
    assert set(result["messages"]) == {"deterministic", "sampled"}
    for senders in result["messages"].values():
        assert set(senders) == {"alpha", "beta"}
        assert all(row["n_steps"] > 0 and len(row["r2"]) == 2 and np.isfinite(row["message_std"]) for row in senders.values())
        assert all({"r2_from_inbox", "r2_from_observation", "r2_from_both"} <= set(row) for row in senders.values())
    # Untrained: message means barely move (mean-head gain 0.01) while the samples carry the unit noise.
    for sender in ("alpha", "beta"):
        deterministic = result["messages"]["deterministic"][sender]["message_std"]
        assert deterministic < 0.1 < result["messages"]["sampled"][sender]["message_std"]
