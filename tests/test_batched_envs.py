"""Native batched envs against the reference loop (:class:`ParallelEnvCopies`), and the loop against the copies."""

from collections.abc import Callable

import numpy as np
import pytest
from pettingzoo.utils.wrappers import BaseParallelWrapper
from toy_envs import CountingEnv

from sb3_fdmarl.envs import cleanup_v0, grid_meet_v0, grid_meet_v1, traffic_junction_v0, traffic_junction_v1
from sb3_fdmarl.envs.batched import BatchedParallelEnv, ParallelEnvCopies, batched_env
from sb3_fdmarl.envs.cleanup_batched import BatchedCleanup
from sb3_fdmarl.envs.grid_meet_batched import BatchedGridMeet
from sb3_fdmarl.envs.traffic_junction_batched import BatchedTrafficJunction

N_ENVS = 4
STEP_FIELDS = (
    "present",
    "rewards",
    "terminated",
    "truncated",
    "step_present",
    "observed_alive",
    "new_life",
    "success",
    "episode_ended",
)


def random_actions(env: BatchedParallelEnv, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {agent: rng.integers(env.action_space(agent).n, size=env.n_envs) for agent in env.possible_agents}


def assert_same_step(native, reference) -> None:
    for field in STEP_FIELDS:
        np.testing.assert_array_equal(getattr(native, field), getattr(reference, field), err_msg=field)
        assert getattr(native, field).dtype == getattr(reference, field).dtype, field
    for field in ("observations", "terminal_observations"):
        for agent, expected in getattr(reference, field).items():
            actual = getattr(native, field)[agent]
            np.testing.assert_array_equal(actual, expected, err_msg=f"{field}[{agent}]")
            assert actual.dtype == expected.dtype and actual.shape == expected.shape


def compare(
    make_env: Callable[[], object],
    n_steps: int,
    native_class: type,
    seed: int = 0,
    between_steps: Callable[[int, list], None] | None = None,
) -> tuple[list, list, int]:
    """Step a native batched env and :class:`ParallelEnvCopies` on twin copies with the same random actions.

    Copies built with a ``render_mode`` are also compared through ``render()`` every 100 steps (their state).

    :param between_steps: ``(step, copies)`` called on both sets of copies before every step
    :return: the native env's copies, the reference's copies and the number of episodes that ended
    """
    native_copies = [make_env() for _ in range(N_ENVS)]
    reference_copies = [make_env() for _ in range(N_ENVS)]
    native, reference = batched_env(native_copies), ParallelEnvCopies(reference_copies)
    assert type(native) is native_class
    first, expected = native.reset(seed=seed), reference.reset(seed=seed)
    np.testing.assert_array_equal(first.present, expected.present)
    for agent in native.possible_agents:
        np.testing.assert_array_equal(first.observations[agent], expected.observations[agent])
    rng, ended = np.random.default_rng(seed), 0
    for step in range(n_steps):
        if between_steps is not None:
            between_steps(step, native_copies)
            between_steps(step, reference_copies)
        actions = random_actions(native, rng)
        result, expected = native.step(actions), reference.step(actions)
        assert_same_step(result, expected)
        ended += int(expected.episode_ended.sum())
        if step % 100 == 99 and native_copies[0].render_mode is not None:
            for env, twin in zip(native_copies, reference_copies, strict=True):
                np.testing.assert_array_equal(env.render(), twin.render())
    return native_copies, reference_copies, ended


def test_parallel_env_copies_matches_direct_stepping():
    make = lambda: traffic_junction_v0.parallel_env(difficulty="easy", vision=1, p_arrive=(0.5, 0.5))  # noqa: E731
    batched, direct = ParallelEnvCopies([make() for _ in range(2)]), [make() for _ in range(2)]
    result = batched.reset(seed=7)
    for index, env in enumerate(direct):
        obs, _ = env.reset(seed=7 + index)
        for agent in env.possible_agents:
            np.testing.assert_array_equal(result.observations[agent][index], obs[agent])
    rng, resets = np.random.default_rng(0), 0
    for _ in range(50):
        actions = random_actions(batched, rng)
        result = batched.step(actions)
        for index, env in enumerate(direct):
            obs, rewards, _, truncations, infos = env.step({agent: int(actions[agent][index]) for agent in env.agents})
            for slot, agent in enumerate(env.possible_agents):
                assert result.rewards[slot, index] == np.float32(rewards[agent])
                assert result.truncated[slot, index] == truncations[agent]
                assert result.observed_alive[slot, index] == infos[agent]["alive"]
                np.testing.assert_array_equal(result.terminal_observations[agent][index], obs[agent])
            if not env.agents:
                resets += 1
                obs, infos = env.reset()
                assert result.episode_ended[index]
            for slot, agent in enumerate(env.possible_agents):
                np.testing.assert_array_equal(result.observations[agent][index], obs[agent] * infos[agent]["alive"])
                assert result.present[slot, index] == infos[agent]["alive"]
    assert resets == 2 * (50 // 20)


@pytest.mark.parametrize("difficulty, vision", [("easy", 1), ("medium", 0), ("medium", 1), ("hard", 1)])
def test_traffic_junction_matches_loop(difficulty, vision):
    make = lambda: traffic_junction_v0.parallel_env(difficulty=difficulty, vision=vision, p_arrive=(0.6, 0.6))  # noqa: E731
    _, _, ended = compare(make, 1000, BatchedTrafficJunction)
    assert ended >= N_ENVS * (1000 // traffic_junction_v0.LAYOUTS[difficulty].max_steps)


@pytest.mark.parametrize("difficulty", ["easy", "hard"])
def test_traffic_junction_v1_matches_loop(difficulty):
    make = lambda: traffic_junction_v1.parallel_env(difficulty=difficulty, vision=1, p_arrive=(0.6, 0.6))  # noqa: E731
    copies, _, _ = compare(make, 1000, BatchedTrafficJunction)
    assert not batched_env(copies).occupied_entries_block


def test_traffic_junction_settings_changed_on_the_copies():
    def change(step: int, copies: list) -> None:
        if step == 150:
            for index, env in enumerate(copies):
                env.set_training_progress(0.25 * index)
        if step == 400:
            copies[1].set_arrival_rate(1.0)
            copies[2].set_arrival_rate(0.0)

    make = lambda: traffic_junction_v0.parallel_env(  # noqa: E731
        difficulty="medium", vision=1, p_arrive=(0.05, 0.9), render_mode="ansi"
    )
    copies, twins, _ = compare(make, 1001, BatchedTrafficJunction, seed=3, between_steps=change)
    assert [env.arrival_rate for env in copies] == [0.05, 1.0, 0.0, 0.05 + 0.85 * 0.75]
    assert all(env.total_steps == 1001 and env.t == 1 for env in copies)
    for env, twin in zip(copies, twins, strict=True):
        assert (env.total_steps, env.t, env.had_collision) == (twin.total_steps, twin.t, twin.had_collision)


def test_traffic_junction_curriculum_steps():
    make = lambda: traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(0.1, 0.9), curriculum_steps=(100, 600))  # noqa: E731
    copies, twins, _ = compare(make, 1000, BatchedTrafficJunction, seed=5)
    assert [env.arrival_rate for env in copies] == [twin.arrival_rate for twin in twins] == [0.9] * N_ENVS
    assert all(env.total_steps == 1000 for env in copies)


def test_traffic_junction_copies_see_the_batched_state():
    copies = [traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0), render_mode="ansi") for _ in range(2)]
    native = batched_env(copies)
    native.reset(seed=0)
    for _ in range(3):
        native.step({agent: np.zeros(2, dtype=np.int64) for agent in native.possible_agents})
    twin = traffic_junction_v0.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0), render_mode="ansi")
    twin.reset(seed=1)
    for _ in range(3):
        twin.step(dict.fromkeys(twin.agents, 0))
    assert copies[1].render() == twin.render()
    assert copies[1].alive.tolist() == twin.alive.tolist() and copies[1].t == twin.t == 3


def test_traffic_junction_copies_must_share_the_layout():
    copies = [traffic_junction_v0.parallel_env(difficulty="easy"), traffic_junction_v0.parallel_env(difficulty="medium")]
    with pytest.raises(ValueError, match="difficulty and vision"):
        batched_env(copies)
    mixed = [traffic_junction_v0.parallel_env(), traffic_junction_v1.parallel_env()]
    assert type(batched_env(mixed)) is ParallelEnvCopies  # copies of two classes: the loop


def test_batched_env_falls_back_to_the_loop():
    wrapped = [BaseParallelWrapper(traffic_junction_v0.parallel_env()) for _ in range(2)]
    assert type(batched_env(wrapped)) is ParallelEnvCopies
    assert type(batched_env([CountingEnv() for _ in range(2)])) is ParallelEnvCopies
    assert type(batched_env([traffic_junction_v0.parallel_env()], native=False)) is ParallelEnvCopies
    with pytest.raises(ValueError, match="at least one"):
        batched_env([])


@pytest.mark.parametrize("kwargs", [{}, {"distance_reward": True, "rewarded_agents": "alpha", "wall_prob": 0.3}])
def test_grid_meet_matches_loop(kwargs):
    _, _, ended = compare(lambda: grid_meet_v0.parallel_env(size=8, **kwargs), 1000, BatchedGridMeet)
    assert ended >= N_ENVS * 1000 // 32


@pytest.mark.parametrize(
    "kwargs",
    [
        {"distance_reward": "potential"},
        {"distance_reward": "potential", "distance_scale": 0.5, "rewarded_agents": "alpha", "slack": 0},
        {"distance_reward": "paper", "slack": 4, "wall_prob": 0.3},
        {"render_mode": "ansi"},
    ],
)
@pytest.mark.parametrize("size", [8, 32])
def test_grid_meet_v1_matches_loop(kwargs, size):
    make_env = lambda: grid_meet_v1.parallel_env(size=size, **kwargs)  # noqa: E731
    copies, twins, ended = compare(make_env, 1000, BatchedGridMeet)
    # random walkers rarely meet: most episodes end at the deadline, far sooner than v0's 4 * size steps
    assert ended >= N_ENVS * 1000 // (size + 4)
    assert [(env.max_steps, env.optimal_steps) for env in copies] == [(env.max_steps, env.optimal_steps) for env in twins]
    assert all(env.max_steps == env.optimal_steps + env.slack for env in copies)


def test_grid_meet_settings_changed_on_the_copies():
    def change(step: int, copies: list) -> None:
        if step == 300:
            copies[0].distance_reward, copies[1].rewarded_agents, copies[2].max_steps = True, "alpha", 5

    make = lambda: grid_meet_v0.parallel_env(size=16, render_mode="ansi")  # noqa: E731
    copies, twins, _ = compare(make, 1000, BatchedGridMeet, seed=2, between_steps=change)
    assert [env.steps for env in copies] == [twin.steps for twin in twins]


def test_grid_meet_invalid_action():
    native = batched_env([grid_meet_v0.parallel_env() for _ in range(2)])
    native.reset(seed=0)
    with pytest.raises(ValueError, match="must be in 0..4"):
        native.step({"alpha": np.array([0, 5]), "beta": np.array([0, 0])})


@pytest.mark.parametrize(
    "kwargs", [{}, {"n_agents": 3, "fixed_view_rotation": False, "beams_visible": False, "render_mode": "rgb_array"}]
)
def test_cleanup_matches_loop(kwargs):
    _, _, ended = compare(lambda: cleanup_v0.parallel_env(max_cycles=300, **kwargs), 1000, BatchedCleanup)
    assert ended == N_ENVS * (1000 // 300)


def test_cleanup_spawns_apples_and_waste():
    """Clean beams only (and moves), so that the river gets clean enough for apples and new waste to spawn."""
    native = batched_env([cleanup_v0.parallel_env(max_cycles=300, render_mode="rgb_array") for _ in range(N_ENVS)])
    reference = ParallelEnvCopies([cleanup_v0.parallel_env(max_cycles=300) for _ in range(N_ENVS)])
    native.reset(seed=1), reference.reset(seed=1)
    rng, densities, apples = np.random.default_rng(1), [], 0
    for _ in range(300):
        actions = {agent: rng.choice([0, 1, 2, 3, 5, 6, 8, 8, 8], size=N_ENVS) for agent in native.possible_agents}
        assert_same_step(native.step(actions), reference.step(actions))
        densities.append(min(env.waste_density for env in native.copies))
        apples = max(apples, max(int(env.apples.sum()) for env in native.copies))
    assert min(densities) < 0.3 and apples > 0
