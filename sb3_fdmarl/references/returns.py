"""Returns of the centralized references: each agent's own return, the team's, and IC3Net's mix of the two."""

from __future__ import annotations

import torch as th


def mixed_returns(
    rewards: th.Tensor,
    life_goes_on: th.Tensor,
    episode_goes_on: th.Tensor,
    last_values: th.Tensor,
    last_present: th.Tensor,
    gamma: float,
    mean_ratio: float,
) -> th.Tensor:
    """
    ``mean_ratio * team return + (1 - mean_ratio) * own return`` of every agent slot at every step of a rollout
    (IC3Net's ``compute_grad``).

    The team return sums the mean reward over the agent slots (absent slots count, with reward 0) up to the
    episode's end; an agent's own return sums its own rewards up to the end of its life (it leaves, or a new agent
    takes its slot). A chain still running at the rollout's end bootstraps from ``last_values``: the own return
    from the slot's own value, the team return from the mean value of the present agents.

    :param rewards: ``(n_steps, n_envs, n_agents)``
    :param life_goes_on: ``(n_steps, n_envs, n_agents)`` float, 1 where the agent acting at step ``t`` still lives
        at ``t + 1``
    :param episode_goes_on: ``(n_steps, n_envs)`` float, 1 where the episode did not end at step ``t``
    :param last_values: ``(n_envs, n_agents)``, the values at the observation after the rollout
    :param last_present: ``(n_envs, n_agents)`` float, the agents present at that observation
    :param gamma: discount
    :param mean_ratio: weight of the team return
    :return: ``(n_steps, n_envs, n_agents)``
    """
    n_present = last_present.sum(dim=1)
    team_bootstrap = (last_values * last_present).sum(dim=1) / n_present.clamp(min=1.0)
    team_next, own_next = team_bootstrap, last_values * last_present
    team_rewards = rewards.mean(dim=2)
    returns = th.zeros_like(rewards)
    for step in reversed(range(rewards.shape[0])):
        team_next = team_rewards[step] + gamma * team_next * episode_goes_on[step]
        own_next = rewards[step] + gamma * own_next * life_goes_on[step]
        returns[step] = mean_ratio * team_next.unsqueeze(1) + (1.0 - mean_ratio) * own_next
    return returns.detach()
