"""grid_meet_v0 against its specification (the env module's docstring)."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_fdmarl.envs import grid_bitboard, grid_meet_v0
from sb3_fdmarl.envs.grid_meet_v0 import bfs_distances, shortest_meeting_time

STAY, NORTH, EAST, SOUTH, WEST = range(5)


@pytest.mark.parametrize("size", [8, 16, 32])
def test_pettingzoo_api(size):
    parallel_api_test(grid_meet_v0.parallel_env(size=size), num_cycles=200)


def test_seeding():
    parallel_seed_test(lambda: grid_meet_v0.parallel_env(size=8))


def _env_with_layout(free: np.ndarray, alpha, beta, **kwargs) -> grid_meet_v0.GridMeetEnv:
    env = grid_meet_v0.parallel_env(size=8, **kwargs)
    env.reset(seed=0)
    env.free = free
    env.positions = np.array([alpha, beta])
    env.optimal_steps = shortest_meeting_time(free, alpha, beta)
    return env


def test_bfs_and_meeting_time_on_a_walled_layout():
    free = np.ones((8, 8), dtype=bool)
    free[:7, 3] = False  # a wall with a gap at the bottom row
    distances = bfs_distances(free, (0, 0))
    assert distances[0, 4] == 7 + 4 + 7  # down to the gap, through it, and back up
    assert distances[0, 3] == -1
    # Brute force: the best pair of cells at Manhattan distance <= 1, each agent walking there (or waiting).
    for alpha, beta in [((0, 0), (0, 6)), ((7, 7), (0, 0)), ((3, 0), (3, 7))]:
        d_a, d_b = bfs_distances(free, alpha), bfs_distances(free, beta)
        cells = np.argwhere(free)
        best = min(
            max(d_a[tuple(x)], d_b[tuple(y)])
            for x in cells
            for y in cells
            if np.abs(x - y).sum() <= 1 and d_a[tuple(x)] >= 0 and d_b[tuple(y)] >= 0
        )
        assert shortest_meeting_time(free, alpha, beta) == best


@pytest.mark.parametrize("shape", [(8, 8), (16, 16), (32, 32), (5, 9)])
def test_bitboards_match_cell_by_cell_bfs(shape):
    """Reachable regions and meeting times of the bitboards against BFS distances on random layouts."""
    rng = np.random.default_rng(0)
    rows, cols = shape
    for _ in range(30):
        free = rng.random(shape) >= 0.3
        cells = np.argwhere(free)
        alpha, beta = (tuple(cells[rng.integers(len(cells))]) for _ in range(2))
        bits = grid_bitboard.to_bits(free)
        np.testing.assert_array_equal(grid_bitboard.to_cells(bits, rows, cols), free)
        region = grid_bitboard.reachable(bits, grid_bitboard.cell_bit(alpha, cols), rows, cols)
        d_a, d_b = bfs_distances(free, alpha), bfs_distances(free, beta)
        np.testing.assert_array_equal(grid_bitboard.to_cells(region, rows, cols), d_a >= 0)
        if d_a[beta] < 0:
            with pytest.raises(ValueError, match="not in one connected region"):
                shortest_meeting_time(free, alpha, beta)
            continue
        best = min(
            max(d_a[tuple(x)], d_b[tuple(x + move)])
            for x in np.argwhere(d_a >= 0)
            for move in grid_meet_v0.MOVES
            if 0 <= x[0] + move[0] < rows and 0 <= x[1] + move[1] < cols and d_b[tuple(x + move)] >= 0
        )
        assert shortest_meeting_time(free, alpha, beta) == best


def test_rewards_bump_meet_and_trajectory_difference():
    free = np.ones((8, 8), dtype=bool)
    free[0, 1] = False
    env = _env_with_layout(free, (0, 0), (0, 4))
    assert env.optimal_steps == 3
    _, rewards, terminations, _, _ = env.step({"alpha": EAST, "beta": STAY})  # alpha bumps into the wall
    assert rewards == {"alpha": -11.0, "beta": -1.0} and not any(terminations.values())
    _, rewards, _, _, _ = env.step({"alpha": NORTH, "beta": WEST})  # alpha bumps into the border
    assert rewards == {"alpha": -11.0, "beta": -1.0} and tuple(env.positions[1]) == (0, 3)
    env.step({"alpha": SOUTH, "beta": WEST})  # (1, 0) and (0, 2)
    _, rewards, terminations, _, _ = env.step({"alpha": EAST, "beta": STAY})  # (1, 1): distance 2
    assert rewards == {"alpha": -1.0, "beta": -1.0} and not any(terminations.values())
    _, rewards, terminations, truncations, infos = env.step({"alpha": EAST, "beta": STAY})  # (1, 2): distance 1
    assert terminations == {"alpha": True, "beta": True} and not any(truncations.values())
    assert rewards == {"alpha": 49.0, "beta": 49.0}
    assert infos["alpha"] == infos["beta"] == {"success": 1.0, "optimal_steps": 3.0, "trajectory_difference": 2.0}
    assert env.agents == []


def test_only_alpha_rewarded_and_distance_reward():
    free = np.ones((8, 8), dtype=bool)
    env = _env_with_layout(free, (0, 0), (0, 4), rewarded_agents="alpha", distance_reward=True)
    _, rewards, _, _, _ = env.step({"alpha": EAST, "beta": STAY})
    assert rewards["beta"] == 0.0
    assert rewards["alpha"] == pytest.approx(-1.0 + 8 / 3)


def test_truncation_after_four_times_size_steps():
    env = grid_meet_v0.parallel_env(size=8, wall_prob=0.0)
    env.reset(seed=3)
    env.positions = np.array([[0, 0], [7, 7]])
    for _step in range(32):
        assert env.agents
        _, _, terminations, truncations, infos = env.step({"alpha": STAY, "beta": STAY})
    assert all(truncations.values()) and not any(terminations.values())
    assert infos["beta"]["success"] == 0.0 and "trajectory_difference" not in infos["beta"]


def test_observation_is_wall_window_and_own_position():
    free = np.ones((8, 8), dtype=bool)
    free[1, 0] = False
    env = _env_with_layout(free, (0, 0), (5, 5))
    obs = env._observations()["alpha"]
    window = obs[:9].reshape(3, 3)
    np.testing.assert_array_equal(window, [[1, 1, 1], [1, 0, 0], [1, 1, 0]])
    np.testing.assert_allclose(obs[9:], [0.0, 0.0])
    assert env.observation_space("alpha").contains(obs)


def test_start_layouts_are_connected_and_apart():
    env = grid_meet_v0.parallel_env(size=16)
    for seed in range(20):
        env.reset(seed=seed)
        alpha, beta = map(tuple, env.positions)
        assert bfs_distances(env.free, alpha)[beta] >= 0
        assert abs(alpha[0] - beta[0]) + abs(alpha[1] - beta[1]) > 1
        assert env.optimal_steps >= 1


def test_render_modes():
    env = grid_meet_v0.parallel_env(size=8, render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (64, 64, 3) and image.dtype == np.uint8
    env = grid_meet_v0.parallel_env(size=8, render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.count("A") == 1 and text.count("B") == 1 and len(text.splitlines()) == 8


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(size=10), r"size must be one of \(8, 16, 32\), got 10"),
        (dict(rewarded_agents="beta"), "rewarded_agents must be one of"),
        (dict(wall_prob=0.7), "wall_prob must be in"),
        (dict(render_mode="human"), "render_mode must be None or one of"),
    ],
)
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        grid_meet_v0.parallel_env(**kwargs)
