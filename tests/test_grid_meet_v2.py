"""grid_meet_v2, the paper's protocol: v0's task seen through the 3x3 window only (walls and partner, no position)."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_fdmarl.envs import grid_meet_v0, grid_meet_v2, make
from sb3_fdmarl.envs.batched import batched_env
from sb3_fdmarl.envs.grid_meet_batched import BatchedGridMeet

STAY, NORTH, EAST, SOUTH, WEST = range(5)


def partner_window(observation: np.ndarray) -> np.ndarray:
    return observation[9:].reshape(3, 3)


@pytest.mark.parametrize("size", [8, 16, 32])
@pytest.mark.parametrize("distance_reward", [False, True])
def test_pettingzoo_api(size, distance_reward):
    parallel_api_test(grid_meet_v2.parallel_env(size=size, distance_reward=distance_reward), num_cycles=200)


def test_seeding():
    parallel_seed_test(lambda: grid_meet_v2.parallel_env(size=8, rewarded_agents="alpha"))


@pytest.mark.parametrize("kwargs", [{}, {"distance_reward": True, "rewarded_agents": "alpha"}])
def test_v0s_layouts_rewards_and_ends_with_the_window_only(kwargs):
    v0, v2 = grid_meet_v0.parallel_env(size=16, **kwargs), grid_meet_v2.parallel_env(size=16, **kwargs)
    assert v2.observation_space("alpha").shape == (18,) and v2.metadata["name"] == "grid_meet_v2"
    assert v2.max_steps == v0.max_steps == 64
    for seed in range(4):
        obs0, _ = v0.reset(seed=seed)
        obs2, _ = v2.reset(seed=seed)
        rng = np.random.default_rng(seed)
        while v0.agents:
            for agent in obs0:
                np.testing.assert_array_equal(obs0[agent][:9], obs2[agent][:9])  # the same wall window
                assert obs2[agent][9:].sum() <= 1
            actions = {agent: int(rng.integers(5)) for agent in v0.agents}
            obs0, rewards0, terminated0, truncated0, infos0 = v0.step(actions)
            obs2, rewards2, terminated2, truncated2, infos2 = v2.step(actions)
            assert (rewards0, terminated0, truncated0, infos0) == (rewards2, terminated2, truncated2, infos2)
        assert not v2.agents


def test_the_partner_shows_in_the_window_where_it_stands():
    env = grid_meet_v2.parallel_env(size=8, wall_prob=0.0)
    env.reset(seed=0)
    env.positions[:] = [[3, 3], [5, 4]]  # out of each other's window
    observations, *_ = env.step({"alpha": STAY, "beta": NORTH})  # beta to (4, 4): diagonal, below right of alpha
    expected = np.zeros((3, 3))
    expected[2, 2] = 1.0
    np.testing.assert_array_equal(partner_window(observations["alpha"]), expected)
    np.testing.assert_array_equal(partner_window(observations["beta"]), expected[::-1, ::-1])
    observations, *_ = env.step({"alpha": NORTH, "beta": STAY})  # distance 3: out of sight again
    assert partner_window(observations["alpha"]).sum() == partner_window(observations["beta"]).sum() == 0


def test_the_wall_window_counts_the_border_as_wall():
    env = grid_meet_v2.parallel_env(size=8, wall_prob=0.0)
    env.reset(seed=0)
    env.positions[:] = [[0, 0], [7, 7]]
    observations, *_ = env.step({"alpha": STAY, "beta": STAY})
    np.testing.assert_array_equal(observations["alpha"][:9].reshape(3, 3), [[1, 1, 1], [1, 0, 0], [1, 0, 0]])
    np.testing.assert_array_equal(observations["beta"][:9].reshape(3, 3), [[0, 0, 1], [0, 0, 1], [1, 1, 1]])


@pytest.mark.parametrize("size", [8, 32])
def test_batched_stepping_matches_the_copies(size):
    make_copies = lambda: [grid_meet_v2.parallel_env(size=size, distance_reward=True) for _ in range(6)]  # noqa: E731
    native, twins = batched_env(make_copies()), make_copies()
    assert isinstance(native, BatchedGridMeet)
    first = native.reset(seed=3)
    expected = {agent: [] for agent in twins[0].possible_agents}
    for index, twin in enumerate(twins):
        observations, _ = twin.reset(seed=3 + index)
        for agent in observations:
            expected[agent].append(observations[agent])
    for agent in expected:
        np.testing.assert_array_equal(first.observations[agent], np.stack(expected[agent]))
    rng = np.random.default_rng(0)
    for _ in range(300):
        actions = {agent: rng.integers(5, size=6) for agent in twins[0].possible_agents}
        step = native.step(actions)
        for index, twin in enumerate(twins):
            observations, rewards, terminated, truncated, _ = twin.step({a: int(v[index]) for a, v in actions.items()})
            ended = terminated["alpha"] or truncated["alpha"]
            for slot, agent in enumerate(twin.possible_agents):
                assert step.rewards[slot, index] == pytest.approx(rewards[agent])
                observed = step.terminal_observations[agent][index] if ended else step.observations[agent][index]
                np.testing.assert_array_equal(observed, observations[agent])
            if ended:
                twin.reset()  # the batched env resets its copies itself, with their own generators


@pytest.mark.parametrize("size", [8, 16, 32])
def test_registered_ids(size):
    env = make(f"grid_meet_v2-{size}x{size}", distance_reward=True, rewarded_agents="alpha")
    assert isinstance(env, grid_meet_v2.GridMeetV2Env) and env.size == size and env.distance_reward


@pytest.mark.parametrize(
    "kwargs, message",
    [({"distance_reward": "potential"}, "distance_reward must be True or False"), ({"size": 10}, "size must be one of")],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        grid_meet_v2.parallel_env(**kwargs)
