"""The measures of ``benchmarks/runners/grid_meet_diagnosis.py`` on cases whose answer is known."""

import numpy as np
import pytest
from helpers import benchmark_module

from sb3_fdmarl.envs.grid_meet_v0 import MOVES

STAY, NORTH, EAST, SOUTH, WEST = range(5)  # the order of grid_meet_v0.MOVES


@pytest.fixture(scope="module")
def diagnosis():
    with benchmark_module("runners.grid_meet_diagnosis") as module:
        yield module


def observation(row: int, col: int, size: int) -> np.ndarray:
    return np.concatenate([np.zeros(9), [row / (size - 1), col / (size - 1)]]).astype(np.float32)


def test_noisy_informed_hears_the_exact_cell_without_noise_and_stays_on_the_grid(diagnosis):
    rng = np.random.default_rng(0)
    exact, noisy = diagnosis.NoisyInformed(0.0), diagnosis.NoisyInformed(5.0)
    exact.reset(16), noisy.reset(16)
    partner = observation(3, 14, 16)
    assert all((exact._heard(partner, rng) == [3, 14]).all() for _ in range(20))
    heard = np.array([noisy._heard(partner, rng) for _ in range(2000)])
    assert heard.min() >= 0 and heard.max() <= 15
    assert heard.std(axis=0).min() > 2.0  # the noise is there
    assert np.abs(np.median(heard, axis=0) - [3, 14]).max() <= 1  # centred on the true cell (clipping aside)


def test_towards_partner_share_counts_moves_that_shorten_the_distance(diagnosis):
    assert (MOVES[[EAST, WEST, NORTH]] == [[0, 1], [0, -1], [-1, 0]]).all()
    size = 8
    # alpha at (2, 2), beta at (2, 6): EAST brings alpha closer, WEST brings beta closer, STAY brings nobody.
    first = ({"alpha": observation(2, 2, size), "beta": observation(2, 6, size)}, {"alpha": EAST, "beta": STAY})
    second = ({"alpha": observation(2, 3, size), "beta": observation(2, 6, size)}, {"alpha": EAST, "beta": WEST})
    third = ({"alpha": observation(2, 4, size), "beta": observation(2, 5, size)}, {"alpha": NORTH, "beta": STAY})
    # Judged against the partner's *previous* cell: step 2 both closer (2 of 2), step 3 none (0 of 2).
    assert diagnosis.towards_partner_share([[first, second, third]], size) == pytest.approx(2 / 4)


def test_probe_error_is_small_for_messages_that_carry_the_cell_and_the_spread_for_noise(diagnosis):
    rng = np.random.default_rng(1)
    episodes = np.repeat(np.arange(40), 25)
    cells = rng.integers(0, 16, size=(len(episodes), 2)).astype(float)
    telling = np.tanh(np.concatenate([cells / 8.0 - 1.0, rng.normal(size=(len(cells), 6))], axis=1))
    exact = diagnosis.probe_error_cells(diagnosis.quadratic_features(telling), cells, episodes)
    silent = diagnosis.probe_error_cells(rng.normal(size=(len(cells), 8)), cells, episodes)
    assert max(exact["rms_error_cells"]) < 0.5
    for error, spread in zip(silent["rms_error_cells"], silent["spread_cells"], strict=True):
        assert error == pytest.approx(spread, rel=0.1)
    assert silent["spread_cells"][0] == pytest.approx(16 / np.sqrt(12), rel=0.15)  # uniform cells' std
