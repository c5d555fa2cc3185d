"""traffic_junction_v1: IC3Net's arrival rule (a new car enters even when a car occupies its entry cell)."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from sb3_fdmarl.envs import traffic_junction_v0, traffic_junction_v1
from sb3_fdmarl.envs.traffic_junction_v0 import BRAKE, COLLISION_PENALTY, LAYOUTS, TIME_PENALTY


def brake_twice(module):
    env = module.parallel_env(difficulty="easy", p_arrive=(1.0, 1.0))
    env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, BRAKE))  # one car arrives at each of the two entries
    return env, env.step(dict.fromkeys(env.agents, BRAKE))  # the cars stay on their entry cells


def test_v0_skips_occupied_entries():
    env, (_, rewards, _, _, infos) = brake_twice(traffic_junction_v0)
    assert env.alive.tolist() == [True, True, False, False, False]
    assert not any(info["collision"] or info["new_life"] for info in infos.values())


def test_v1_places_cars_on_occupied_entries():
    env, (_, rewards, _, _, infos) = brake_twice(traffic_junction_v1)
    assert env.metadata["name"] == "traffic_junction_v1"
    assert env.alive.tolist() == [True, True, True, True, False]
    assert [info["new_life"] for info in infos.values()] == [False, False, True, True, False]
    assert [info["collision"] for info in infos.values()] == [True, True, True, True, False]
    cells = env._car_cells()
    assert cells[0] == cells[2] and cells[1] == cells[3], "each new car shares the entry cell of the waiting car"
    assert rewards["car_0"] == rewards["car_1"] == pytest.approx(TIME_PENALTY + COLLISION_PENALTY)
    assert rewards["car_2"] == rewards["car_3"] == COLLISION_PENALTY  # no step on the road yet
    env.step(dict.fromkeys(env.agents, BRAKE))
    assert env.alive.sum() == 5  # the last free slot fills; the sixth arrival finds no slot


@pytest.mark.parametrize("difficulty", ["easy", "medium", "hard"])
def test_v1_matches_v0_where_entries_are_free(difficulty):
    """With every car driving on, entry cells are free at every arrival: both versions give one trajectory."""
    v0 = traffic_junction_v0.parallel_env(difficulty=difficulty, p_arrive=(0.3, 0.3))
    v1 = traffic_junction_v1.parallel_env(difficulty=difficulty, p_arrive=(0.3, 0.3))
    v0.reset(seed=4), v1.reset(seed=4)
    for _ in range(LAYOUTS[difficulty].max_steps):
        obs0 = v0.step(dict.fromkeys(v0.agents, 0))[0]
        obs1 = v1.step(dict.fromkeys(v1.agents, 0))[0]
        for agent in v0.possible_agents:
            np.testing.assert_array_equal(obs0[agent], obs1[agent])


@pytest.mark.parametrize("difficulty", ["easy", "hard"])
def test_parallel_api(difficulty):
    parallel_api_test(traffic_junction_v1.parallel_env(difficulty=difficulty, vision=1, p_arrive=(0.5, 0.5)), num_cycles=100)
    parallel_seed_test(lambda: traffic_junction_v1.parallel_env(difficulty=difficulty, p_arrive=(0.5, 0.5)))
