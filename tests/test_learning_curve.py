"""The benchmarks' learning curves (``benchmarks/common/learning_curve.py``)."""

import numpy as np
import pytest
from helpers import benchmark_module

from sb3_fdmarl import FDMARL, evaluate_team
from sb3_fdmarl.envs import make


@pytest.fixture(scope="module")
def learning_curve():
    with benchmark_module("common.learning_curve") as module:
        yield module


def env_fn():
    return make("grid_meet_v1-8x8")


def test_curve_has_a_point_per_evaluation_and_its_last_point_is_the_trained_team(learning_curve):
    team = FDMARL("MlpCommPolicy", env_fn, n_envs=2, seed=0, comm_dim=2, agent_kwargs=dict(n_steps=4))
    callbacks = learning_curve.curve_callbacks(env_fn, every=32, episodes=3, eval_seed=7)
    team.learn(96, callback=list(callbacks.values()))
    record = learning_curve.curve_record(callbacks, "success")
    assert record["episodes"] == 3
    assert record["env_steps"] == [32, 64, 96]
    assert set(record) == {"episodes", "env_steps", "success_deterministic", "success_sampled"}
    assert all(len(record[key]) == 3 for key in ("success_deterministic", "success_sampled"))
    episodes = evaluate_team(team, env_fn, n_episodes=3, deterministic=True, seed=7)["episodes"]
    final = np.mean([episode["metrics"]["success"] for episode in episodes])
    assert record["success_deterministic"][-1] == pytest.approx(final)
    returns = learning_curve.curve_record(callbacks, "return", name="team_return")
    assert returns["team_return_deterministic"][-1] == pytest.approx(np.mean([e["return"] for e in episodes]))


def test_curve_is_off_without_a_frequency_and_rejects_an_unknown_metric(learning_curve):
    assert learning_curve.curve_callbacks(env_fn, every=0, episodes=3, eval_seed=0) == {}
    callbacks = learning_curve.curve_callbacks(env_fn, every=32, episodes=3, eval_seed=0)
    with pytest.raises(ValueError, match="'win'"):
        learning_curve.curve_record(callbacks, "win")
