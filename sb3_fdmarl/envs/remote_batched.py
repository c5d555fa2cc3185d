"""Env copies stepped on Ray actors (env runners), with the batched API every engine steps: ``FDMARL(env_runners=N)``.

For heavy envs (SMAX): the ``n_envs`` copies are split over ``N`` actors, each stepping its share as one batched env
(:func:`~sb3_fdmarl.envs.batched.batched_env`, the env's own batched implementation where it has one); per env step
the driver sends each runner its copies' actions and concatenates the results. Copy ``i`` is seeded with ``seed + i``
as in one process, so the steps are the same. Ray is an optional extra: ``pip install 'sb3_fdmarl[ray]'``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from pettingzoo import ParallelEnv

from sb3_fdmarl.envs.batched import BatchedParallelEnv, BatchedReset, BatchedStep, batched_env
from sb3_fdmarl.optional_ray import import_ray

Batch = TypeVar("Batch", BatchedReset, BatchedStep)


class EnvRunner:
    """A Ray actor holding ``n_envs`` copies of ``env_fn``'s env, stepped as one batched env."""

    def __init__(self, env_fn: Callable[[], ParallelEnv], n_envs: int, native: bool):
        self.env = batched_env([env_fn() for _ in range(n_envs)], native=native)

    def reset(self, seed: int | None) -> BatchedReset:
        return self.env.reset(seed=seed)

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        return self.env.step(actions)

    def set_training_progress(self, fraction: float) -> None:
        """Drive its copies' arrival curriculum (``ArrivalCurriculumCallback`` forwards it here)."""
        for copy in self.env.copies:
            getattr(copy, "unwrapped", copy).set_training_progress(fraction)


def _concatenated(parts: Sequence[Batch]) -> Batch:
    """One batch of all copies: per-agent dicts and ``(n_envs, ...)`` arrays along axis 0, ``(n_agents, n_envs)`` along 1."""
    fields: dict[str, Any] = {}
    for name in parts[0]._fields:
        values = [getattr(part, name) for part in parts]
        if values[0] is None:
            fields[name] = None
        elif isinstance(values[0], dict):
            fields[name] = {key: np.concatenate([value[key] for value in values]) for key in values[0]}
        else:
            fields[name] = np.concatenate(values, axis=0 if name == "episode_ended" else 1)
    return type(parts[0])(**fields)


class RemoteBatchedEnv(BatchedParallelEnv):
    """
    ``len(copies)`` env copies stepped on ``n_runners`` Ray actors (:class:`EnvRunner`).

    :param copies: the team's local copies (``team.envs``): their spaces; the runners build their own with ``env_fn``
    :param env_fn: builds one copy (called in the runners)
    :param n_runners: actors to split the copies over (1 to ``len(copies)``)
    :param native: each runner uses the env's own batched implementation where it has one
    :param num_cpus: CPUs each runner reserves
    """

    def __init__(
        self,
        copies: Sequence[ParallelEnv],
        env_fn: Callable[[], ParallelEnv],
        n_runners: int,
        native: bool = True,
        num_cpus: float = 1.0,
    ):
        super().__init__(copies)
        if not 1 <= n_runners <= self.n_envs:
            raise ValueError(f"env_runners must be between 1 and n_envs={self.n_envs}, got {n_runners}")
        self.ray = import_ray("env_runners")
        if not self.ray.is_initialized():
            self.ray.init(include_dashboard=False)
        sizes = [len(share) for share in np.array_split(np.arange(self.n_envs), n_runners)]
        self.bounds = np.cumsum([0, *sizes])
        runner = self.ray.remote(EnvRunner).options(num_cpus=num_cpus, scheduling_strategy="SPREAD")
        self.runners = [runner.remote(env_fn, size, native) for size in sizes]

    def reset(self, seed: int | None = None) -> BatchedReset:
        offsets = self.bounds[:-1]
        calls = [
            runner.reset.remote(None if seed is None else seed + int(o))
            for runner, o in zip(self.runners, offsets, strict=True)
        ]
        return _concatenated(self.ray.get(calls))

    def step(self, actions: dict[str, np.ndarray]) -> BatchedStep:
        shares = [
            {agent_id: np.asarray(value)[start:stop] for agent_id, value in actions.items()}
            for start, stop in zip(self.bounds[:-1], self.bounds[1:], strict=True)
        ]
        return _concatenated(
            self.ray.get([runner.step.remote(share) for runner, share in zip(self.runners, shares, strict=True)])
        )

    def set_training_progress(self, fraction: float) -> None:
        """Forward an arrival curriculum's progress to every runner's copies."""
        self.ray.get([runner.set_training_progress.remote(fraction) for runner in self.runners])
