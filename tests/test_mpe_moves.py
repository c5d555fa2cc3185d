import numpy as np
import pytest
from gymnasium import spaces
from mpe2 import simple_reference_v3, simple_speaker_listener_v4
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_fdmarl.envs import make
from sb3_fdmarl.envs.mpe_moves import N_MOVES, MovesOnly


def test_moves_only_passes_pettingzoo_api_and_seed_tests():
    env = make("simple_reference_v3-moves")
    assert all(env.action_space(agent) == spaces.Discrete(N_MOVES) for agent in env.possible_agents)
    parallel_api_test(env, num_cycles=60)
    parallel_seed_test(lambda: make("simple_reference_v3-moves"))


@pytest.mark.parametrize("say", [0, 7])
def test_a_move_is_the_env_action_with_the_fixed_say(say):
    wrapped = MovesOnly(simple_reference_v3.parallel_env(continuous_actions=False, local_ratio=0.0), say=say)
    plain = simple_reference_v3.parallel_env(continuous_actions=False, local_ratio=0.0)
    rng = np.random.default_rng(0)
    for seed in range(2):
        observations, _ = wrapped.reset(seed=seed)
        expected, _ = plain.reset(seed=seed)
        while plain.agents:
            moves = {agent: int(rng.integers(N_MOVES)) for agent in plain.agents}
            observations, rewards, *_ = wrapped.step(moves)
            expected, expected_rewards, *_ = plain.step({agent: say * N_MOVES + m for agent, m in moves.items()})
            for agent in expected:
                np.testing.assert_array_equal(observations[agent], expected[agent])
                assert rewards[agent] == expected_rewards[agent]
                heard = observations[agent][-10:]  # the partner's say, one-hot: always the fixed symbol
                assert heard.argmax() == say and heard.sum() == 1.0


def test_moves_only_rejects_bad_input():
    env = make("simple_reference_v3-moves")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action 5 is not a move"):
        env.step({agent: 5 for agent in env.agents})
    with pytest.raises(ValueError, match="say=10"):
        MovesOnly(simple_reference_v3.parallel_env(continuous_actions=False), say=10)
    with pytest.raises(ValueError, match="continuous_actions=False"):
        MovesOnly(simple_reference_v3.parallel_env(continuous_actions=True))
    with pytest.raises(ValueError, match="both moves and speaks"):  # the speaker cannot move, the listener is silent
        MovesOnly(simple_speaker_listener_v4.parallel_env(continuous_actions=False))
