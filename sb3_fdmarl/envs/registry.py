"""Environment ids for sb3_fdmarl, stored in PettingZoo's own parallel registry.

PettingZoo (>= 1.27) keeps a registry (``pettingzoo.register`` / ``pettingzoo.make``). Our ids live there under
the ``sb3_fdmarl/`` namespace, so ``pettingzoo.make("parallel", "sb3_fdmarl/cleanup")`` works too; this module
adds the short-id API used across the package and helpful errors for unknown ids::

    from sb3_fdmarl.envs import make

    env = make("traffic_junction-hard", vision=1)

Entry points are ``"module:function"`` strings, imported on first ``make``, so registering needs neither the
env's module nor its optional dependencies (``mpe2``, ``jaxmarl``).

SMAC: the paper's maps 3m, 2s3z, 5m_vs_6m and 3s5z_vs_3s6z are ``smax-<map>`` (JaxMARL's SMAX, extra ``smax``);
its fifth map, 2c_vs_64zg, has no SMAX counterpart (SMAX has no colossi), so there is no id for it.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable
from typing import Any

import pettingzoo
from pettingzoo import ParallelEnv
from pettingzoo.env_registry.exceptions import FailedToImport

from sb3_fdmarl.envs.kwargs_check import check_env_kwargs

NAMESPACE = "sb3_fdmarl"

_ids: dict[str, str] = {}  # our id -> id in pettingzoo.parallel_registry


def register(env_id: str, entry_point: str | Callable[..., ParallelEnv], **default_kwargs: Any) -> None:
    """Register a parallel environment under ``env_id``.

    :param env_id: The new id, e.g. ``"traffic_junction-easy"``.
    :param entry_point: ``"module:function"`` (imported lazily) or a callable returning a ``ParallelEnv``.
    :param default_kwargs: Keyword arguments passed to the entry point; ``make`` may override them.
    :raises ValueError: If ``env_id`` is already registered or ``entry_point`` is a malformed string.
    """
    if env_id in _ids:
        raise ValueError(f"Environment id {env_id!r} is already registered.")
    if isinstance(entry_point, str) and entry_point.count(":") != 1:
        raise ValueError(f"entry_point={entry_point!r} must have the form 'module:function'.")
    full_id = pettingzoo.EnvSpec(id=f"{NAMESPACE}/{env_id}").id  # PettingZoo rewrites a "_vN" suffix as "-vN"
    pettingzoo.register("parallel", full_id, entry_point, kwargs=dict(default_kwargs))
    _ids[env_id] = full_id


def make(env_id: str, **kwargs: Any) -> ParallelEnv:
    """Create the parallel environment registered under ``env_id``.

    :param env_id: A registered id (see :func:`registered_ids`).
    :param kwargs: Overrides of the registered keyword arguments.
    :return: A new environment instance.
    :raises ValueError: If ``env_id`` is not registered (the message suggests the closest ids), or a keyword
        argument is unknown to the env or of the wrong type (checked against the entry point's signature and type
        hints).
    :raises ImportError: If the environment's package (e.g. ``mpe2``) is not installed.
    """
    if env_id not in _ids:
        close = difflib.get_close_matches(env_id, _ids, n=3)
        hint = f" Did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"Unknown environment id {env_id!r}.{hint} Registered ids: {registered_ids()}.")
    try:
        entry_point, raw_env = pettingzoo.spec("parallel", _ids[env_id]).entry_point, None
        if isinstance(entry_point, str):
            module_name, function = entry_point.split(":")
            module = importlib.import_module(module_name)
            entry_point, raw_env = getattr(module, function), getattr(module, "raw_env", None)
    except ImportError as error:
        raise ImportError(f"Environment {env_id!r} could not be imported: {error}") from error
    check_env_kwargs(env_id, entry_point, kwargs, raw_env)
    try:
        return pettingzoo.make("parallel", _ids[env_id], **kwargs)
    except FailedToImport as error:
        raise ImportError(f"Environment {env_id!r} could not be imported: {error.__cause__}") from error


def registered_ids() -> list[str]:
    """All registered environment ids, sorted."""
    return sorted(_ids)


for _difficulty in ("easy", "medium", "hard"):
    register(f"traffic_junction-{_difficulty}", "sb3_fdmarl.envs.traffic_junction_v0:parallel_env", difficulty=_difficulty)
    # v1: IC3Net's arrival rule; "traffic_junction_v1-easy", not "...-v1", which PettingZoo would read as a version
    register(f"traffic_junction_v1-{_difficulty}", "sb3_fdmarl.envs.traffic_junction_v1:parallel_env", difficulty=_difficulty)
register("cleanup", "sb3_fdmarl.envs.cleanup_v0:parallel_env")
for _size in (8, 16, 32):
    register(f"grid_meet-{_size}x{_size}", "sb3_fdmarl.envs.grid_meet_v0:parallel_env", size=_size)
    register(f"grid_meet_v1-{_size}x{_size}", "sb3_fdmarl.envs.grid_meet_v1:parallel_env", size=_size)
    register(f"grid_meet_v2-{_size}x{_size}", "sb3_fdmarl.envs.grid_meet_v2:parallel_env", size=_size)
for _scenario in ("3m", "2s3z", "5m_vs_6m", "3s5z_vs_3s6z"):  # the paper's SMAC maps; 2c_vs_64zg has no SMAX counterpart
    register(f"smax-{_scenario}", "sb3_fdmarl.envs.smax_v0:parallel_env", scenario=_scenario)
register("simple_speaker_listener_v4", "mpe2.simple_speaker_listener_v4:parallel_env", continuous_actions=False)
register("simple_reference_v3", "mpe2.simple_reference_v3:parallel_env", continuous_actions=False)
# the same task with the env's say channel out of the actions: five moves each (sb3_fdmarl.envs.mpe_moves)
register("simple_reference_v3-moves", "sb3_fdmarl.envs.mpe_moves:simple_reference_moves")

SHIPPED_IDS: tuple[str, ...] = tuple(registered_ids())
"""The ids this package registers itself (``register`` may add more at run time)."""
