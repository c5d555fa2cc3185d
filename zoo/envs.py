"""Env ids from ``sb3_fdmarl.envs.registry``, checked once and turned into env factories."""

import functools
from typing import Any

from sb3_fdmarl.envs.registry import make
from sb3_fdmarl.team import EnvFn
from zoo.utils import ZooError


def make_env_fn(env_id: str, env_kwargs: dict[str, Any] | None = None, **extra_kwargs: Any) -> EnvFn:
    """
    A factory of ``env_id`` environments, after building one to check the id and the kwargs.

    Parameters
    ----------
    env_id
        A registered id (``grid_meet-8x8``, ``traffic_junction-easy``, ...).
    env_kwargs
        Keyword arguments of the env (``--env-kwargs`` / YAML ``env_kwargs``).
    extra_kwargs
        More keyword arguments, e.g. ``render_mode="rgb_array"``.

    Raises
    ------
    ZooError
        For an unknown id (the message names the closest ids), bad kwargs or a missing optional package.
    """
    kwargs = {**(env_kwargs or {}), **extra_kwargs}
    try:
        make(env_id, **kwargs).close()
    except (ValueError, TypeError, ImportError) as error:
        raise ZooError(f"cannot make env {env_id!r}: {error}") from None
    return functools.partial(make, env_id, **kwargs)
