"""A leaner ``step`` for mpe2 envs behind PettingZoo's ``aec_to_parallel`` wrapper, with the same results.

PettingZoo turns an AEC env into a parallel one with ``aec_to_parallel_wrapper``, whose ``step`` calls the AEC env's
``last()`` before each agent's move (an observation it throws away) and reads the AEC state (``agents``,
``agent_selection``, ``rewards``, ...) through every wrapper's ``__getattr__``. On mpe2's
``simple_speaker_listener_v4`` that is about 40 % of a step. :func:`parallel_step_function` returns ``env.step`` for
every env except the ones where skipping both is known to change nothing: an ``aec_to_parallel_wrapper`` around
mpe2's ``SimpleEnv`` (whose ``observe`` draws no random numbers and changes no state) with only the wrappers in
:data:`STATELESS_AEC_WRAPPERS` between them. There the returned function does what
``aec_to_parallel_wrapper.step`` does (each agent's move through the wrappers, so their checks still run, then the
observations through the wrappers), reading the state from the unwrapped env, which is where those wrappers forward
every read. ``tests/test_aec_parallel_step.py`` compares it with ``env.step`` step by step.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any

from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import aec_to_parallel_wrapper
from pettingzoo.utils.wrappers import (
    AssertOutOfBoundsWrapper,
    BaseWrapper,
    ClipOutOfBoundsWrapper,
    OrderEnforcingWrapper,
)

ParallelStep = Callable[[dict[str, Any]], tuple[dict, dict, dict, dict, dict]]

STATELESS_AEC_WRAPPERS = (OrderEnforcingWrapper, AssertOutOfBoundsWrapper, ClipOutOfBoundsWrapper)
"""AEC wrappers that hold none of the env's state (they check or clip actions and forward every attribute read)."""


def _is_mpe2_env(env: AECEnv) -> bool:
    try:
        from mpe2._mpe_utils.simple_env import SimpleEnv
    except ImportError:
        return False
    return isinstance(env, SimpleEnv)


def _lean_step_applies(env: ParallelEnv) -> bool:
    if type(env) is not aec_to_parallel_wrapper:
        return False
    layer = env.aec_env
    while isinstance(layer, BaseWrapper):
        if type(layer) not in STATELESS_AEC_WRAPPERS:
            return False
        layer = layer.env
    return _is_mpe2_env(layer)


def parallel_step_function(env: ParallelEnv) -> ParallelStep:
    """
    The function that steps ``env``: ``env.step``, or an equivalent leaner step for an mpe2 env behind PettingZoo's
    ``aec_to_parallel_wrapper`` (see the module docstring).

    :param env: a PettingZoo parallel env
    :return: a function of the actions dict returning ``(observations, rewards, terminations, truncations, infos)``
    """
    if not _lean_step_applies(env):
        return env.step
    aec_env = env.aec_env
    raw = aec_env.unwrapped

    def step(actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        rewards: defaultdict[str, float] = defaultdict(int)
        for agent in raw.agents:
            if agent != raw.agent_selection:
                raise AssertionError(
                    f"expected agent {agent} got agent {raw.agent_selection}, Parallel environment wrapper expects "
                    "agents to step in a cycle."
                )
            aec_env.step(actions[agent])
            for other in raw.agents:
                rewards[other] += raw.rewards[other]
        terminations = dict(raw.terminations)
        truncations = dict(raw.truncations)
        infos = dict(raw.infos)
        observations = {agent: aec_env.observe(agent) for agent in raw.agents}
        while raw.agents and (raw.terminations[raw.agent_selection] or raw.truncations[raw.agent_selection]):
            aec_env.step(None)
        env.agents = raw.agents
        return observations, rewards, terminations, truncations, infos

    return step
