"""``benchmarks/runners/tj_diagnosis.py``: Traffic Junction collisions sorted by cause."""

import numpy as np
import pytest
from helpers import benchmark_module

from sb3_fdmarl.envs.traffic_junction_v0 import BRAKE, GAS
from sb3_fdmarl.envs.traffic_junction_v1 import parallel_env


@pytest.fixture(scope="module")
def diagnosis():
    with benchmark_module("runners.tj_diagnosis") as module:
        yield module


def place(env, cars):
    """Put cars (slot -> (route, position on route, last action, arrived)) on an empty easy grid."""
    env.reset(seed=0)
    env.alive[:], env.arrived[:] = False, False
    for slot, (route, position, action, arrived) in cars.items():
        env.alive[slot], env.route_id[slot], env.route_pos[slot] = True, route, position
        env.last_action[slot], env.arrived[slot] = action, arrived


def junction_positions(env):
    """Each route's position on the one cell both routes of easy share."""
    cell = np.intersect1d(env.route_cells[0, : env.route_len[0]], env.route_cells[1, : env.route_len[1]])
    assert cell.size == 1
    return [int(np.flatnonzero(env.route_cells[route] == cell[0])[0]) for route in (0, 1)]


def test_causes_and_persisting_collisions(diagnosis):
    env = parallel_env(difficulty="easy")
    p0, p1 = junction_positions(env)
    place(env, {0: (0, p0, GAS, False), 1: (1, p1, GAS, False), 2: (0, 1, GAS, False)})
    events, current = diagnosis.collision_events(env, set())
    assert [(e["cause"], e["both_moved"], e["slots"]) for e in events] == [("junction", True, [0, 1])]
    assert diagnosis.collision_events(env, current)[0] == []  # the same cars in the same cell: not new

    place(env, {0: (0, 3, BRAKE, False), 1: (0, 3, GAS, False)})
    events, current = diagnosis.collision_events(env, set())
    assert [(e["cause"], e["both_moved"]) for e in events] == [("same_road", False)]
    env.route_pos[[0, 1]] += 1  # overlapping cars that drive on together stay one collision
    assert diagnosis.collision_events(env, current)[0] == []
    env.alive[2], env.route_id[2], env.route_pos[2], env.last_action[2] = True, 0, 4, GAS  # a third car joins
    events, current = diagnosis.collision_events(env, current)
    assert [e["slots"] for e in events] == [[0, 1, 2]]
    env.route_pos[[0, 1]] += 1  # two of the three drive on: still the same collision
    assert diagnosis.collision_events(env, current)[0] == []

    place(env, {0: (1, 0, BRAKE, False), 4: (1, 0, GAS, True)})
    assert [(e["cause"], e["both_moved"]) for e in diagnosis.collision_events(env, set())[0]] == [("entry", False)]

    place(env, {0: (0, p0, GAS, False), 1: (1, p1 - 1, GAS, False)})
    assert diagnosis.collision_events(env, set())[0] == []


def test_always_gas_fails_only_at_the_junction(diagnosis):
    _, env_fn = diagnosis.env_fns(diagnosis.TASKS["traffic_junction_v1-easy"])
    team = diagnosis.AlwaysGas(env_fn().possible_agents)
    summary = diagnosis.play(team, env_fn, episodes=30, seed=diagnosis.eval_seed(0), messages="live")
    assert summary["failed_episodes"] == round(30 * (1 - summary["success"])) > 0
    assert summary["first_collision_cause"] == {"entry": 0, "junction": summary["failed_episodes"], "same_road": 0}
    assert summary["new_collisions"]["junction"] == summary["new_collisions_both_moved"]["junction"] > 0
