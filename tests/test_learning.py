"""Learning sanity check: only a message can carry the speaker's private bit to the listener."""

import pytest
from toy_envs import ReferentialGame

from sb3_fdmarl import FDMARL, evaluate_team


def _accuracy(comm_dim: int, influence_coef: float) -> float:
    team = FDMARL(
        "MlpCommPolicy",
        ReferentialGame,
        n_envs=8,
        comm_dim=comm_dim,
        influence_coef=influence_coef,
        seed=0,
        policy_kwargs=dict(net_arch=[32]),
        agent_kwargs=dict(n_steps=2, learning_rate=3e-3, ent_coef=0.01),
    )
    team.learn(4000)
    return evaluate_team(team, ReferentialGame, n_episodes=200, seed=123)["metrics"]["success"]["mean"]


@pytest.mark.parametrize("influence_coef", [0.1, 0.0])
def test_listener_learns_the_private_bit_through_messages(influence_coef):
    assert _accuracy(comm_dim=2, influence_coef=influence_coef) >= 0.9


def test_without_channel_the_listener_guesses():
    assert 0.35 <= _accuracy(comm_dim=0, influence_coef=0.0) <= 0.65
