"""grid_meet_v1: v0's task with a deadline of optimal_steps + slack and potential-based distance shaping."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_fdmarl.envs import grid_meet_v0, grid_meet_v1, make
from sb3_fdmarl.envs.batched import ParallelEnvCopies, batched_env
from sb3_fdmarl.envs.grid_meet_batched import BatchedGridMeet
from sb3_fdmarl.envs.grid_meet_v0 import shortest_meeting_time

STAY, NORTH, EAST, SOUTH, WEST = range(5)
OPEN = np.ones((8, 8), dtype=bool)


def walled() -> np.ndarray:
    free = OPEN.copy()
    free[:7, 3] = False  # a wall with a gap at the bottom row
    return free


def random_episode(env, seed: int, action_seed: int = 0) -> list[tuple[dict, dict, dict, dict, dict]]:
    """Steps of one episode under uniform random actions drawn from their own generator."""
    env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    steps = []
    while env.agents:
        steps.append(env.step({agent: int(rng.integers(5)) for agent in env.agents}))
    return steps


@pytest.mark.parametrize("size", [8, 16, 32])
@pytest.mark.parametrize("distance_reward", [None, "paper", "potential"])
def test_pettingzoo_api(size, distance_reward):
    parallel_api_test(grid_meet_v1.parallel_env(size=size, distance_reward=distance_reward), num_cycles=200)


def test_seeding():
    parallel_seed_test(lambda: grid_meet_v1.parallel_env(size=8, distance_reward="potential"))


def test_same_layouts_and_observations_as_v0():
    v0, v1 = grid_meet_v0.parallel_env(size=16), grid_meet_v1.parallel_env(size=16, slack=0)
    for seed in range(5):
        obs0, _ = v0.reset(seed=seed)
        obs1, _ = v1.reset(seed=seed)
        np.testing.assert_array_equal(v0.free, v1.free)
        np.testing.assert_array_equal(v0.positions, v1.positions)
        assert v0.optimal_steps == v1.optimal_steps
        for agent in obs0:
            np.testing.assert_array_equal(obs0[agent], obs1[agent])
    assert v1.metadata["name"] == "grid_meet_v1" and v0.metadata["name"] == "grid_meet_v0"
    assert v1.observation_space("alpha") == v0.observation_space("alpha") and v1.action_space("beta").n == 5


@pytest.mark.parametrize("slack", [0, 1, 3])
@pytest.mark.parametrize(
    ("free", "alpha", "beta"), [(OPEN, (0, 0), (7, 7)), (walled(), (0, 0), (0, 6)), (walled(), (3, 0), (3, 7))]
)
def test_deadline_is_optimal_steps_plus_slack_on_fixed_layouts(slack, free, alpha, beta):
    env = grid_meet_v1.parallel_env(size=8, slack=slack)
    env.reset(seed=0, options={"layout": (free, alpha, beta)})
    optimal = shortest_meeting_time(free, alpha, beta)
    assert env.optimal_steps == optimal and env.max_steps == optimal + slack
    assert tuple(env.positions[0]) == alpha and tuple(env.positions[1]) == beta
    np.testing.assert_array_equal(env.free, free)
    for step in range(1, optimal + slack + 1):
        _, _, terminations, truncations, infos = env.step({"alpha": STAY, "beta": STAY})
        assert not any(terminations.values())
        assert all(truncations.values()) == (step == optimal + slack) and any(truncations.values()) == all(
            truncations.values()
        )
    assert not env.agents
    assert infos["alpha"] == {"success": 0.0, "optimal_steps": float(optimal), "deadline": float(optimal + slack)}


def test_random_layouts_get_their_own_deadline():
    env = grid_meet_v1.parallel_env(size=16, slack=2)
    deadlines = set()
    for seed in range(10):
        env.reset(seed=seed)
        assert env.max_steps == env.optimal_steps + 2
        deadlines.add(env.max_steps)
        steps = random_episode(env, seed)
        assert len(steps) <= env.optimal_steps + 2
    assert len(deadlines) > 1


def test_meeting_exactly_at_the_deadline_succeeds_and_one_wasted_step_fails():
    env = grid_meet_v1.parallel_env(size=8, slack=0)
    env.reset(options={"layout": (OPEN, (0, 0), (0, 4))})
    assert env.max_steps == 2
    env.step({"alpha": EAST, "beta": WEST})
    _, rewards, terminations, truncations, infos = env.step({"alpha": EAST, "beta": WEST})
    assert all(terminations.values()) and not any(truncations.values())
    assert infos["beta"] == {"success": 1.0, "optimal_steps": 2.0, "trajectory_difference": 0.0, "deadline": 2.0}
    assert rewards == {"alpha": 49.0, "beta": 49.0}
    env.reset(options={"layout": (OPEN, (0, 0), (0, 4))})
    env.step({"alpha": STAY, "beta": STAY})
    _, _, terminations, truncations, infos = env.step({"alpha": EAST, "beta": WEST})  # distance 2 at the deadline
    assert not any(terminations.values()) and all(truncations.values()) and infos["alpha"]["success"] == 0.0


@pytest.mark.parametrize("scale", [1.0, 0.25])
@pytest.mark.parametrize("rewarded_agents", ["both", "alpha"])
def test_potential_shaping_sums_to_the_distance_change(scale, rewarded_agents):
    kwargs = dict(size=8, slack=6, rewarded_agents=rewarded_agents)
    shaped = grid_meet_v1.parallel_env(distance_reward="potential", distance_scale=scale, **kwargs)
    plain = grid_meet_v1.parallel_env(distance_reward=None, **kwargs)
    for seed in range(8):
        shaped.reset(seed=seed)
        d_0 = int(np.abs(shaped.positions[0] - shaped.positions[1]).sum())
        shaped_steps, plain_steps = random_episode(shaped, seed), random_episode(plain, seed)
        assert len(shaped_steps) == len(plain_steps)  # the shaping changes rewards only
        d_t = int(np.abs(shaped.positions[0] - shaped.positions[1]).sum())
        for agent in ("alpha", "beta"):
            shaping = [step[1][agent] - base[1][agent] for step, base in zip(shaped_steps, plain_steps, strict=True)]
            if agent == "beta" and rewarded_agents == "alpha":
                assert all(step[1]["beta"] == 0.0 for step in shaped_steps)
            else:
                assert sum(shaping) == pytest.approx(scale * (d_0 - d_t))


def test_potential_shaping_per_step():
    env = grid_meet_v1.parallel_env(size=8, distance_reward="potential", distance_scale=0.5, slack=4)
    env.reset(options={"layout": (OPEN, (0, 0), (0, 5))})
    _, rewards, _, _, _ = env.step({"alpha": EAST, "beta": WEST})  # distance 5 -> 3
    assert rewards == {"alpha": -1.0 + 0.5 * 2, "beta": -1.0 + 0.5 * 2}
    _, rewards, _, _, _ = env.step({"alpha": WEST, "beta": STAY})  # 3 -> 4
    assert rewards == {"alpha": -1.5, "beta": -1.5}
    _, rewards, _, _, _ = env.step({"alpha": NORTH, "beta": STAY})  # a bump: no move, no shaping
    assert rewards == {"alpha": -11.0, "beta": -1.0}


@pytest.mark.parametrize("paper", ["paper", True])
def test_paper_distance_reward_is_v0s(paper):
    v0 = grid_meet_v0.parallel_env(size=8, distance_reward=True)
    v1 = grid_meet_v1.parallel_env(size=8, distance_reward=paper, slack=4)
    assert v1.distance_reward_mode == "paper"
    for seed in range(5):
        steps1 = random_episode(v1, seed)
        steps0 = random_episode(v0, seed)[: len(steps1)]
        for step0, step1 in zip(steps0, steps1, strict=True):
            assert step0[1] == step1[1]
            np.testing.assert_array_equal(step0[0]["alpha"], step1[0]["alpha"])


def test_no_distance_reward():
    for off in (None, False):
        env = grid_meet_v1.parallel_env(size=8, distance_reward=off, slack=4)
        env.reset(options={"layout": (OPEN, (0, 0), (0, 5))})
        assert env.distance_reward_mode is None
        assert env.step({"alpha": EAST, "beta": WEST})[1] == {"alpha": -1.0, "beta": -1.0}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(distance_reward="shaped"), "distance_reward must be one of None, False, True, 'paper', 'potential'"),
        (dict(slack=-1), "slack must be an integer >= 0"),
        (dict(slack=1.5), "slack must be an integer >= 0"),
        (dict(distance_scale=-0.1), "distance_scale must be a number >= 0"),
        (dict(size=10), "size must be one of"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        grid_meet_v1.parallel_env(**kwargs)


def test_bad_layouts():
    env = grid_meet_v1.parallel_env(size=8)
    with pytest.raises(ValueError, match="shape"):
        env.reset(options={"layout": (np.ones((4, 4), dtype=bool), (0, 0), (3, 3))})
    with pytest.raises(ValueError, match="outside"):
        env.reset(options={"layout": (OPEN, (0, 0), (8, 0))})
    with pytest.raises(ValueError, match="more than one cell apart"):
        env.reset(options={"layout": (OPEN, (0, 0), (0, 1))})
    with pytest.raises(ValueError, match="connected"):
        env.reset(options={"layout": (walled(), (0, 3), (0, 5))})  # alpha on a wall


@pytest.mark.parametrize("size", [8, 16, 32])
def test_registered_ids(size):
    env = make(f"grid_meet_v1-{size}x{size}", slack=3)
    assert isinstance(env, grid_meet_v1.GridMeetV1Env) and env.size == size and env.slack == 3
    assert make(f"grid_meet_v1-{size}x{size}").slack == grid_meet_v1.DEFAULT_SLACK


def test_batched_stepping_is_native_for_one_version():
    copies = [grid_meet_v1.parallel_env(size=8, distance_reward="potential") for _ in range(2)]
    assert isinstance(batched_env(copies), BatchedGridMeet)
    mixed = [grid_meet_v1.parallel_env(size=8), grid_meet_v0.parallel_env(size=8)]
    assert isinstance(batched_env(mixed), ParallelEnvCopies)
    with pytest.raises(ValueError, match="one version and size"):
        BatchedGridMeet(mixed)

    class Variant(grid_meet_v1.GridMeetV1Env):  # a subclass may step differently: the per-copy loop
        pass

    assert isinstance(batched_env([Variant(size=8) for _ in range(2)]), ParallelEnvCopies)
