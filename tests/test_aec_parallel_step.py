import numpy as np
import pytest
from mpe2 import simple_reference_v3, simple_speaker_listener_v4
from pettingzoo.utils.conversions import aec_to_parallel
from pettingzoo.utils.wrappers import OrderEnforcingWrapper, TerminateIllegalWrapper

from sb3_fdmarl.envs import grid_meet_v1
from sb3_fdmarl.envs.aec_parallel_step import parallel_step_function
from sb3_fdmarl.envs.batched import ParallelEnvCopies


def _assert_same_step(expected: tuple, got: tuple) -> None:
    for want, have in zip(expected, got, strict=True):
        assert list(want) == list(have)
        for agent in want:
            np.testing.assert_array_equal(np.asarray(want[agent]), np.asarray(have[agent]))


@pytest.mark.parametrize(
    "make_env",
    [
        lambda: simple_speaker_listener_v4.parallel_env(continuous_actions=False, max_cycles=25),
        lambda: simple_reference_v3.parallel_env(continuous_actions=True, max_cycles=10),
    ],
)
def test_lean_mpe2_step_equals_pettingzoo_step(make_env):
    reference, lean = make_env(), make_env()
    step = parallel_step_function(lean)
    assert step != lean.step  # the lean path applies to mpe2 behind aec_to_parallel
    rng = np.random.default_rng(0)
    for seed in range(3):
        _assert_same_step(reference.reset(seed=seed), lean.reset(seed=seed))
        while reference.agents:
            assert lean.agents == reference.agents
            actions = {}
            for agent in reference.agents:
                space = reference.action_space(agent)
                space.seed(int(rng.integers(2**31)))
                actions[agent] = space.sample()
            _assert_same_step(reference.step(actions), step(actions))
        assert lean.agents == reference.agents == []


def test_lean_step_keeps_the_wrappers_checks():
    env = simple_speaker_listener_v4.parallel_env(continuous_actions=False)
    env.reset(seed=0)
    step = parallel_step_function(env)
    with pytest.raises(AssertionError, match="action is not in action space"):
        step({agent: 99 for agent in env.agents})


def test_other_envs_step_through_their_own_step():
    ours = grid_meet_v1.parallel_env(size=8)
    assert parallel_step_function(ours) == ours.step
    # a wrapper that holds state of its own (TerminateIllegalWrapper rewrites rewards and terminations) keeps env.step
    from mpe2.simple_speaker_listener.simple_speaker_listener import raw_env

    guarded = aec_to_parallel(OrderEnforcingWrapper(TerminateIllegalWrapper(raw_env(), illegal_reward=-1)))
    assert parallel_step_function(guarded) == guarded.step


def test_env_copies_use_the_lean_step_for_mpe2():
    copies = ParallelEnvCopies([simple_speaker_listener_v4.parallel_env(continuous_actions=False) for _ in range(2)])
    assert all(step != env.step for step, env in zip(copies._step_functions, copies.copies, strict=True))
