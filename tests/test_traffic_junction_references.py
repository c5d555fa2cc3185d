"""The scripted Traffic Junction references of ``benchmarks/references/traffic_junction_references.py``."""

import numpy as np
import pytest
from helpers import benchmark_module

from sb3_fdmarl.envs import make


@pytest.fixture(scope="module")
def references():
    with benchmark_module("references.traffic_junction_references") as module:
        yield module.REFERENCES


def success_rate(references, policy: str, env_id: str, n_episodes: int, **env_kwargs) -> float:
    rng, successes = np.random.default_rng(0), []
    for episode in range(n_episodes):
        env = make(env_id, **env_kwargs)
        env.reset(seed=episode)
        while env.agents:
            _, _, _, _, infos = env.step(references[policy](env, rng))
        successes.append(next(iter(infos.values()))["success"])
    return float(np.mean(successes))


@pytest.mark.parametrize("level", ["easy", "medium", "hard"])
def test_the_informed_convention_never_collides_where_arrivals_wait_for_a_free_entry(references, level):
    dense = dict(p_arrive=(0.3, 0.3))  # busier than any level's final rate
    assert success_rate(references, "informed", f"traffic_junction-{level}", 12, **dense) == 1.0
    assert success_rate(references, "always_gas", f"traffic_junction-{level}", 12, **dense) < 0.9


def test_the_informed_convention_brakes_for_crossing_traffic(references):
    env = make("traffic_junction_v1-easy", p_arrive=(0.2, 0.2))
    env.reset(seed=0)
    base, braked = env.unwrapped, 0
    while env.agents:
        actions = references["informed"](env, np.random.default_rng(0))
        braked += sum(action == 1 for agent, action in actions.items() if base.alive[env.possible_agents.index(agent)])
        env.step(actions)
    assert braked > 0
