"""
Evaluation of the centralized references, with the interventions the decentralized teams get.

``communication="zero"``: nobody hears anything; ``"shuffle"``: at every step, each present sender's hidden state
is replaced by the one the same agent slot sends at that step in another evaluation episode (a random derangement
among the episodes where that slot is present). Their differences from ``"live"`` are the **channel value** and
the **content value**, as :func:`sb3_fdmarl.evaluation.channel_values` measures them for a team.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import torch as th
from pettingzoo import ParallelEnv
from torch.distributions import Categorical

from sb3_fdmarl.envs.batched import batched_env
from sb3_fdmarl.references.comm_network import fresh_slots, restart_slots, stack_agents

if TYPE_CHECKING:
    from sb3_fdmarl.references.trainer import CentralizedCommTrainer

MAX_EPISODE_STEPS = 100_000


def shuffled_sources(present: np.ndarray, playing: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """
    For each (episode, agent slot), the episode whose message that slot sends instead of its own.

    :param present: ``(n_episodes, n_agents)`` bool
    :param playing: ``(n_episodes,)`` bool, the episodes still being measured (finished ones are not drawn from)
    :param rng: the generator of the derangements
    :return: ``(n_episodes, n_agents)`` episode indices, and how many present senders kept their own message
        (a slot present in one episode only)
    """
    sources = np.tile(np.arange(present.shape[0])[:, None], (1, present.shape[1]))
    kept = 0
    for slot in range(present.shape[1]):
        pool = np.flatnonzero(present[:, slot] & playing)
        if pool.size == 1:
            kept += 1
        elif pool.size > 1:
            order = rng.permutation(pool)
            sources[order, slot] = np.roll(order, -1)
    return sources, kept


def evaluate_reference(
    trainer: CentralizedCommTrainer,
    env_fn: Callable[[], ParallelEnv],
    n_episodes: int = 100,
    seed: int = 0,
    deterministic: bool = True,
    communication: str = "live",
) -> dict[str, Any]:
    """
    Play ``n_episodes`` episodes side by side (episode ``i`` reset with ``seed + i``) and summarise them.

    :param trainer: a :class:`~sb3_fdmarl.references.trainer.CommNet` or ``IC3Net``
    :param env_fn: the evaluation env (e.g. Traffic Junction at its final arrival rate)
    :param n_episodes: episodes to play
    :param seed: seed of the first episode
    :param deterministic: the most likely action and gate, or sampled ones
    :param communication: ``"live"``, ``"zero"`` or ``"shuffle"`` (module docstring)
    :return: ``success`` (mean of the env's success flag at the episode's end, ``None`` if it reports none),
        ``episode_return`` (the team's summed reward, mean), their per-episode values, ``n_unshuffled``
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes} must be >= 1")
    network, agents = trainer.network, trainer.possible_agents
    vec_env = batched_env([env_fn() for _ in range(n_episodes)])
    reset = vec_env.reset(seed=seed)
    obs = stack_agents(reset.observations, agents)
    present = th.as_tensor(reset.present.T.copy())
    state = network.initial_state(n_episodes, len(agents))
    speaking = th.zeros_like(present) if network.gated else th.ones_like(present)
    playing = np.ones(n_episodes, dtype=bool)
    returns, success = np.zeros(n_episodes), np.full(n_episodes, np.nan)
    rng, n_unshuffled = np.random.default_rng(seed), 0
    for _ in range(MAX_EPISODE_STEPS):
        source = None
        if communication == "shuffle":
            sources, kept = shuffled_sources(present.numpy() & speaking.numpy(), playing, rng)
            source, n_unshuffled = th.as_tensor(sources), n_unshuffled + kept
        with th.no_grad():
            out = network(obs, present, speaking, state, communication=communication, message_source=source)
        actions = _choose(out.action_logits, deterministic)
        result = vec_env.step({agent: actions[:, i].numpy() for i, agent in enumerate(agents)})
        returns[playing] += result.rewards.T[playing].sum(axis=1)
        ended = result.episode_ended & playing
        if ended.any():
            flags = result.success.T[ended]
            reported = ~np.isnan(flags).all(axis=1)
            success[np.flatnonzero(ended)[reported]] = np.nanmax(flags[reported], axis=1)
        playing &= ~result.episode_ended
        if not playing.any():
            break
        next_present = th.as_tensor(result.present.T.copy())
        fresh = fresh_slots(result)
        state = restart_slots(out.state, fresh)
        if out.gate_logits is not None:
            speaking = th.where(fresh, th.zeros_like(fresh), _choose(out.gate_logits, deterministic).bool())
        obs, present = stack_agents(result.observations, agents), next_present
    else:
        raise RuntimeError(f"{int(playing.sum())} evaluation episodes did not end within {MAX_EPISODE_STEPS} steps")
    measured = ~np.isnan(success)
    return dict(
        success=float(success[measured].mean()) if measured.any() else None,
        episode_return=float(returns.mean()),
        successes=success.tolist(),
        episode_returns=returns.tolist(),
        n_episodes=n_episodes,
        n_unshuffled=n_unshuffled,
    )


def reference_channel_values(
    trainer: CentralizedCommTrainer,
    env_fn: Callable[[], ParallelEnv],
    n_episodes: int = 100,
    seed: int = 0,
    deterministic: bool = True,
) -> dict[str, Any]:
    """
    Live, zeroed and shuffled communication on the same episodes, and the channel and content values of each
    metric (``live - zero`` and ``live - shuffle``).

    :return: ``{"evaluations": {mode: evaluate_reference(...)}, "success": {...}, "episode_return": {...}}`` where
        each metric maps ``live``, ``zero``, ``shuffle``, ``channel_value``, ``content_value`` (``None`` for a
        metric the env does not report)
    """
    evaluations = {
        mode: evaluate_reference(trainer, env_fn, n_episodes, seed, deterministic, communication=mode)
        for mode in ("live", "zero", "shuffle")
    }
    summary: dict[str, Any] = {"evaluations": evaluations}
    for metric in ("success", "episode_return"):
        values = {mode: evaluation[metric] for mode, evaluation in evaluations.items()}
        if any(value is None for value in values.values()):
            summary[metric] = None
            continue
        summary[metric] = {
            **values,
            "channel_value": values["live"] - values["zero"],
            "content_value": values["live"] - values["shuffle"],
        }
    return summary


def _choose(logits: th.Tensor, deterministic: bool) -> th.Tensor:
    return logits.argmax(dim=-1) if deterministic else Categorical(logits=logits).sample()
