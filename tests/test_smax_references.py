"""The scripted focus-fire reference of ``benchmarks/references/smax_references.py`` on observations whose answer is known."""

import numpy as np
import pytest
from helpers import benchmark_module

N_ALLIES, N_ENEMIES, N_FEATURES = 3, 3, 6
NORTH, EAST, SOUTH, WEST, STOP = range(5)


@pytest.fixture(scope="module")
def references():
    with benchmark_module("references.smax_references") as module:
        yield module


def observation(enemies: list[tuple[float, float, float]]) -> np.ndarray:
    """An ally's unit-list observation with the given (health, dx, dy) per enemy and zeros elsewhere."""
    obs = np.zeros((N_ALLIES - 1 + N_ENEMIES) * N_FEATURES + 8, dtype=np.float32)
    for index, (health, dx, dy) in enumerate(enemies):
        start = (N_ALLIES - 1 + index) * N_FEATURES
        obs[start : start + 3] = health, dx, dy
    return obs


def mask(attackable: tuple[int, ...] = (), unavailable_moves: tuple[int, ...] = ()) -> np.ndarray:
    available = np.zeros(5 + N_ENEMIES, dtype=np.int8)
    available[:5] = 1
    available[list(unavailable_moves)] = 0
    available[[5 + enemy for enemy in attackable]] = 1
    return available


def act(references, obs: np.ndarray, available: np.ndarray) -> int:
    return references.focus_fire_action(obs, available, N_ALLIES, N_ENEMIES, N_FEATURES)


def test_attacks_the_weakest_enemy_in_range(references):
    obs = observation([(0.9, 0.1, 0.0), (0.2, 0.9, 0.0), (0.5, 0.0, 0.1)])
    assert act(references, obs, mask(attackable=(0, 2))) == 5 + 2  # enemy 1 is weaker but out of range


@pytest.mark.parametrize("offset, move", [((0.5, 0.1), EAST), ((-0.1, -0.6), SOUTH), ((0.0, 0.4), NORTH)])
def test_moves_toward_the_closest_enemy_it_sees(references, offset, move):
    obs = observation([(0.8, *offset), (0.8, -0.9, 0.9), (0.0, 0.0, 0.0)])  # enemy 2 unseen (health 0)
    assert act(references, obs, mask()) == move


def test_heads_east_when_no_enemy_is_seen_and_stops_where_it_cannot(references):
    obs = observation([(0.0, 0.0, 0.0)] * N_ENEMIES)
    assert act(references, obs, mask()) == EAST
    assert act(references, obs, mask(unavailable_moves=(EAST,))) == STOP


def test_an_unknown_reference_is_refused_before_any_env_is_made(references):
    with pytest.raises(ValueError, match="unknown reference 'greedy'; allowed: \\('random', 'focus_fire'\\)"):
        references.reference_win_rate("3m", "greedy", 1)
