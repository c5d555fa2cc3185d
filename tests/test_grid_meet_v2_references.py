"""The scripted references of grid_meet_v2: the corner convention meets with no channel and reads only the window."""

import numpy as np
import pytest

from benchmarks.references.communication_references import GRID_V2_REFERENCES, CornerConvention, evaluate_reference
from sb3_fdmarl.envs import grid_meet_v2


@pytest.mark.parametrize("size", [8, 16, 32])
def test_the_corner_convention_meets_on_an_open_grid(size: int):
    env = grid_meet_v2.parallel_env(size=size, wall_prob=0.0)
    policy, rng = CornerConvention(), np.random.default_rng(0)
    for seed in range(5):
        observations, _ = env.reset(seed=seed)
        infos: dict = {}
        while env.agents:
            observations, _, _, _, infos = env.step(policy.act(env, observations, None, rng))
        assert infos["alpha"]["success"] == 1.0
        assert env.unwrapped.steps <= 2 * size  # a walk to the corner, not a search


def test_the_corner_convention_acts_on_the_window_alone():
    """The same observations give the same actions in another env whose agents stand elsewhere on another map."""
    policy = CornerConvention()
    first, second = grid_meet_v2.parallel_env(size=16), grid_meet_v2.parallel_env(size=16)
    observations, _ = first.reset(seed=1)
    second.reset(seed=2)
    assert not np.array_equal(first.unwrapped.positions, second.unwrapped.positions)
    actions = policy.act(first, observations, None, np.random.default_rng(3))
    assert policy.act(second, observations, None, np.random.default_rng(3)) == actions


@pytest.mark.parametrize("size", [8, 16, 32])
def test_the_convention_is_a_reference_and_beats_random(size: int):
    assert "corner" in GRID_V2_REFERENCES
    job = dict(task=f"grid_meet_v2-{size}x{size}", seed=0, eval_episodes=40, env_overrides={})
    corner = evaluate_reference(dict(job, method="corner"))
    random = evaluate_reference(dict(job, method="random"))
    assert corner["success"] > random["success"] + 0.1
