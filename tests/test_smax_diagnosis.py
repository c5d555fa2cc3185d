"""The measures of ``benchmarks/runners/smax_diagnosis.py`` on cases whose answer is known."""

import numpy as np
import pytest
from helpers import benchmark_module

FIRST_ATTACK = 5  # 3m: 4 moves, stop, then one attack per enemy


@pytest.fixture(scope="module")
def diagnosis():
    with benchmark_module("runners.smax_diagnosis") as module:
        yield module


def mask(*in_range: int) -> np.ndarray:
    available = np.zeros(8, dtype=np.int8)
    available[:5] = 1
    available[[FIRST_ATTACK + enemy for enemy in in_range]] = 1
    return available


def test_firing_counts_on_known_steps(diagnosis):
    health = np.array([30.0, 10.0, 45.0])
    masks = {"a": mask(0, 1), "b": mask(1), "c": mask()}
    # a attacks the weaker of its two enemies, b the only one in range, c cannot fire (and moves).
    counts = diagnosis.firing_counts({"a": FIRST_ATTACK + 1, "b": FIRST_ATTACK + 1, "c": 1}, masks, health)
    assert counts == {"able": 2, "fired": 2, "weakest": 2, "multi_attack_steps": 1, "same_target_steps": 1}
    # a attacks the stronger one, b stops although it could fire: one attack, not a multi-attack step.
    counts = diagnosis.firing_counts({"a": FIRST_ATTACK, "b": 4, "c": 1}, masks, health)
    assert counts == {"able": 2, "fired": 1, "weakest": 0, "multi_attack_steps": 0, "same_target_steps": 0}
    masks = {"a": mask(0, 1), "b": mask(0, 1)}
    counts = diagnosis.firing_counts({"a": FIRST_ATTACK, "b": FIRST_ATTACK + 1}, masks, health)
    assert (counts["multi_attack_steps"], counts["same_target_steps"], counts["weakest"]) == (1, 0, 1)


def test_touching_walls_is_smaxs_rule(diagnosis):
    positions = np.array([[0.0, 5.0], [5.0, 32.0], [16.0, 16.0], [31.9, 0.1], [-1.0, 3.0]])
    np.testing.assert_array_equal(diagnosis.touching_walls(positions, 32.0, 32.0), [True, True, False, False, True])


def test_out_of_sight_is_smaxs_sight_test(diagnosis):
    # two allies (sight 9 and 6), two enemies; the second ally is dead, the first enemy too
    positions = np.array([[0.0, 0.0], [20.0, 0.0], [5.0, 0.0], [9.5, 0.0]])
    sight_ranges = np.array([9.0, 6.0, 9.0, 9.0])
    alive = np.array([True, False, False, True])
    assert diagnosis.out_of_sight(alive, positions, sight_ranges, n_allies=2)  # the dead enemy at 5 does not count
    positions[3] = [8.9, 0.0]
    assert not diagnosis.out_of_sight(alive, positions, sight_ranges, n_allies=2)
    positions[3] = [9.0, 0.0]  # at the range itself: unseen, as in SMAX (distance < range)
    assert diagnosis.out_of_sight(alive, positions, sight_ranges, n_allies=2)
    alive[1] = True  # the second ally (sight 6) at 20 is 11 from the enemy: unseen; at 14 it sees it
    assert diagnosis.out_of_sight(alive, positions, sight_ranges, n_allies=2)
    positions[1] = [14.0, 0.0]
    assert not diagnosis.out_of_sight(alive, positions, sight_ranges, n_allies=2)


def test_focus_fire_measures_are_those_of_its_rule(diagnosis):
    pytest.importorskip("jax", reason="the smax extra is not installed: pip install 'sb3_fdmarl[smax]'")
    from sb3_fdmarl.envs import make

    env = make("smax-3m")
    measures = diagnosis.play(env, diagnosis.reference_policy("focus_fire", env), episodes=4)
    assert measures["won"] + measures["lost"] + measures["timed_out"] == pytest.approx(1.0)
    assert 0.0 <= measures["timed_out_out_of_sight"] <= measures["timed_out"]
    assert measures["fires_when_able"] == 1.0 and measures["weakest_target"] == 1.0  # its rule, by construction
    assert measures["ally_deaths_by_walls"] == 0.0  # it never walks off the map
    deaths = measures["ally_deaths_in_combat"]
    assert 0.0 <= deaths <= 3.0 and measures["enemies_killed"] <= 3.0
    assert measures["lost"] == 0.0 or deaths > 0.0


def test_a_team_with_a_channel_plays_through_the_diagnosis(diagnosis, tmp_path):
    pytest.importorskip("jax", reason="the smax extra is not installed: pip install 'sb3_fdmarl[smax]'")
    from sb3_fdmarl import FDMARL
    from sb3_fdmarl.envs import make

    team = FDMARL("MlpCommPolicy", lambda: make("smax-3m"), n_envs=2, comm_dim=2, seed=0, agent_kwargs=dict(n_steps=8))
    team.learn(2 * 8 * 2)
    team.save(tmp_path / "team")
    loaded = FDMARL.load(tmp_path / "team", env_fn=lambda: make("smax-3m"), n_envs=1)
    env = make("smax-3m")
    for deterministic in (True, False):
        measures = diagnosis.play(env, diagnosis.team_policy(loaded, deterministic), episodes=2)
        assert measures["won"] + measures["lost"] + measures["timed_out"] == pytest.approx(1.0)
        assert measures["mean_length"] >= 1
