"""Env ids from ``sb3_fdmarl.envs.registry``, checked once and turned into env factories."""

import functools
from typing import Any

from pettingzoo import ParallelEnv

from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
from sb3_fdmarl.envs.registry import make
from sb3_fdmarl.team import EnvFn
from zoo.utils import ZooError


def make_env_fn(env_id: str, env_kwargs: dict[str, Any] | None = None, **extra_kwargs: Any) -> EnvFn:
    """
    A factory of ``env_id`` environments, after building one to check the id and the kwargs.

    :param env_id: A registered id (``grid_meet-8x8``, ``traffic_junction-easy``, ...).
    :param env_kwargs: Keyword arguments of the env (``--env-kwargs`` / YAML ``env_kwargs``).
    :param extra_kwargs: More keyword arguments, e.g. ``render_mode="rgb_array"``.
    :raises ZooError: For an unknown id (the message names the closest ids), bad kwargs or a missing optional
        package.
    """
    kwargs = {**(env_kwargs or {}), **extra_kwargs}
    try:
        make(env_id, **kwargs).close()
    except (ValueError, TypeError, ImportError) as error:
        raise ZooError(f"cannot make env {env_id!r}: {error}") from None
    return functools.partial(make, env_id, **kwargs)


class AtCurriculumEnd:
    """
    An env factory whose envs sit at the end of their arrival curriculum (``set_training_progress(1.0)``), where
    the zoo evaluates a team trained with ``arrival_curriculum`` (the paper's protocol: evaluate at the final rate).

    :param env_fn: the training env factory
    """

    def __init__(self, env_fn: EnvFn):
        self.env_fn = env_fn

    def __call__(self) -> ParallelEnv:
        env = self.env_fn()
        env.unwrapped.set_training_progress(1.0)
        return env


def curriculum_env_fn(env_id: str, env_fn: EnvFn) -> AtCurriculumEnd:
    """
    Check that ``env_fn``'s envs have an arrival curriculum the zoo can drive, and return their evaluation factory.

    :raises ZooError: for an env without ``set_training_progress`` or one that drives its own curriculum
    """
    env = env_fn()
    try:
        ArrivalCurriculumCallback.check_env(0, env)
    except ValueError as error:
        raise ZooError(f"arrival_curriculum cannot drive {env_id!r}: {error}") from None
    finally:
        env.close()
    return AtCurriculumEnd(env_fn)
