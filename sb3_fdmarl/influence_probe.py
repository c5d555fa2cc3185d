"""
How much a trained team's messages influence the partners, whatever the team was trained with: a probe.

Every agent gets a fresh model of its partners for each influence target (the paper's eq. (2), ``"message"``, and the
action influence, ``"action"``), trained on the team's own rollouts with its policies frozen; the mean influence is
then measured on further rollouts, with counterfactual messages from each agent's message policy (``"policy"``, the
paper's) and among the messages it sent in the rollout (``"marginal"``), whatever the team was trained with. So a
team trained without any influence (``fdmarl_grounded``) is measured the same way as one trained on it. Each agent's
probe reads only that agent's own buffer and the messages it received. The probe's rollouts move the team's env
state, step counter and episode statistics on, draw actions from torch's global generator as training does, and
advance each agent's ``influence_generator``; the probe models' seeded initialisation does not reseed the global
generator.
"""

from collections.abc import Sequence

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

from sb3_fdmarl.action_influence import (
    INFLUENCE_TARGETS,
    action_context_dim,
    action_influence,
    action_moc_nll,
)
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.comm_batches import steps_tensor
from sb3_fdmarl.influence import influence_reward
from sb3_fdmarl.moc import ModelOfOtherCommunication
from sb3_fdmarl.rollout_batches import (
    build_action_influence_batch,
    build_action_moc_batch,
    build_influence_batch,
    moc_batch_of_pairs,
    next_features,
)
from sb3_fdmarl.team import FDMARL


def _probe_model(agent: CommA2C, target: str) -> ModelOfOtherCommunication:
    policy = agent.policy
    features_dim = policy.features_dim
    if target == "action":
        features_dim = action_context_dim(features_dim, agent.comm_dim, policy.n_other_agents)
    return ModelOfOtherCommunication(
        features_dim, agent.comm_dim, policy.n_other_agents, policy.moc_net_arch, policy.activation_fn
    )


def _train_step(agent: CommA2C, target: str, moc: ModelOfOtherCommunication, optimizer: th.optim.Optimizer) -> None:
    steps = agent.rollout_buffer.with_final()
    if target == "action":
        batch = build_action_moc_batch(agent.policy, agent.rollout_buffer, steps)
        loss = None if batch is None else action_moc_nll(moc, batch)
    else:
        batch = moc_batch_of_pairs(agent.policy, agent.rollout_buffer, steps, next_features(agent.policy, steps))
        loss = None if batch is None else moc.nll(batch.features, batch.own_messages, batch.targets, batch.target_mask)
    if loss is not None:
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()


def _influence(agent: CommA2C, target: str, moc: ModelOfOtherCommunication, source: str) -> tuple[float, float]:
    """The summed influence and the number of counted steps of the agent's current rollout."""
    steps = agent.rollout_buffer.with_final()
    with th.no_grad():
        if target == "action":
            action_batch = build_action_influence_batch(agent.policy, agent.rollout_buffer, steps)
            valid = action_batch.valid
            receivers = action_batch.receivers * steps_tensor(agent.device, valid.astype(np.float32))[:, None]
            counterfactuals = agent.sample_counterfactuals(action_batch.current_obs, action_batch.actions, source)
            values = action_influence(moc, action_batch.contexts, action_batch.sent_messages, counterfactuals, receivers)
        else:
            batch = build_influence_batch(agent.policy, agent.rollout_buffer, steps, next_features(agent.policy, steps))
            valid = batch.valid
            receivers = batch.receivers
            counterfactuals = agent.sample_counterfactuals(batch.current_obs, batch.actions, source)
            values = influence_reward(moc, batch.next_features, batch.sent_messages, counterfactuals, receivers)
    influence = values.cpu().numpy().reshape(valid.shape) * valid
    answered = (receivers > 0).any(-1).cpu().numpy().reshape(valid.shape)
    counted = valid * (agent.rollout_buffer.active > 0) * answered
    return float(influence[counted > 0].sum()), float(counted.sum())


def probe_influence(
    team: FDMARL,
    targets: Sequence[str] = INFLUENCE_TARGETS,
    n_train_rollouts: int = 60,
    n_measure_rollouts: int = 20,
    learning_rate: float = 1e-3,
    seed: int = 0,
) -> dict[str, float]:
    """
    The team's mean influence per counted step (an agent acted, its life goes on, a partner can answer), pooled over
    its agents with a channel and partners, for each target and counterfactual source.

    :param team: a trained team (its policies are not changed; its env state and step counter move on)
    :param targets: the influence targets to measure
    :param n_train_rollouts: rollouts the probe models train on, one Adam step each per rollout
    :param n_measure_rollouts: rollouts the influence is then averaged over
    :param learning_rate: Adam learning rate of the probe models
    :param seed: seed of the probe models' initialisation
    :return: ``{target: mean influence}`` with policy counterfactuals and ``{f"{target}_marginal": ...}`` with marginal
        ones (NaN for a team without a channel)
    """
    keys = [f"{target}{suffix}" for target in targets for suffix in ("", "_marginal")]
    agents = {agent_id: agent for agent_id, agent in team.agents.items() if agent.policy.has_moc}
    if not agents:
        return {key: float("nan") for key in keys}
    with th.random.fork_rng(devices=[]):
        th.manual_seed(seed)
        models = {(agent_id, target): _probe_model(agent, target) for agent_id, agent in agents.items() for target in targets}
    optimizers = {key: th.optim.Adam(moc.parameters(), lr=learning_rate) for key, moc in models.items()}
    callbacks: dict[str, BaseCallback] = {agent_id: CallbackList([]) for agent_id in team.possible_agents}
    for agent_id, callback in callbacks.items():
        callback.init_callback(team.agents[agent_id])
    if not team.has_rollout_state:  # a loaded team: its agents' rollout state and envs are set up, nothing is trained
        team.learn(0)
    team_callback = CallbackList([])
    team_callback.init_callback(team)  # type: ignore[arg-type]
    totals = {key: [0.0, 0.0] for key in keys}
    for rollout in range(n_train_rollouts + n_measure_rollouts):
        team.collect_rollouts(callbacks, team_callback)
        for (agent_id, target), moc in models.items():
            agent = agents[agent_id]
            if rollout < n_train_rollouts:
                _train_step(agent, target, moc, optimizers[agent_id, target])
                continue
            for suffix, source in (("", "policy"), ("_marginal", "marginal")):
                total, count = _influence(agent, target, moc, source)
                totals[target + suffix][0] += total
                totals[target + suffix][1] += count
    return {key: total / count if count else float("nan") for key, (total, count) in totals.items()}
