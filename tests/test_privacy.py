"""The privacy boundary: agents share nothing but the messages the router delivers."""

import itertools
from pathlib import Path

import numpy as np
import torch as th
from helpers import collect_rollout
from mpe2 import simple_speaker_listener_v4
from test_import_layout import _import_graph
from toy_envs import CountingEnv

from sb3_fdmarl import FDMARL


def speaker_listener_env():
    return simple_speaker_listener_v4.parallel_env(continuous_actions=False, max_cycles=25)


def _team(env_fn=speaker_listener_env, n_envs=2) -> FDMARL:
    return FDMARL(
        "MlpCommPolicy",
        env_fn,
        n_envs=n_envs,
        comm_dim=3,
        seed=0,
        policy_kwargs=dict(net_arch=[16]),
        agent_kwargs=dict(n_steps=5),
    )


def _storages(agent) -> set[int]:
    tensors = list(agent.policy.parameters()) + list(agent.policy.buffers())
    return {t.untyped_storage().data_ptr() for t in tensors}


def test_parameters_optimizers_and_buffers_are_disjoint():
    team = _team(CountingEnv, n_envs=1)
    agents = list(team.agents.values())
    for first, second in itertools.combinations(agents, 2):
        assert not _storages(first) & _storages(second)
        assert first.policy.optimizer is not second.policy.optimizer
        assert first.policy.moc_optimizer is not second.policy.moc_optimizer
        assert first.rollout_buffer is not second.rollout_buffer
        assert first.env is not second.env
    for agent in agents:
        optimizer_params = {id(p) for group in agent.policy.optimizer.param_groups for p in group["params"]}
        moc_params = {id(p) for group in agent.policy.moc_optimizer.param_groups for p in group["params"]}
        assert optimizer_params == {id(p) for p in agent.policy.policy_parameters()}
        assert moc_params == {id(p) for p in agent.policy.moc.parameters()}
        assert not optimizer_params & moc_params


def test_an_update_changes_only_the_updating_agents_parameters():
    team = _team()
    collect_rollout(team)
    before = {agent_id: [p.detach().clone() for p in agent.policy.parameters()] for agent_id, agent in team.agents.items()}
    team.agents["listener_0"].train()
    for agent_id, agent in team.agents.items():
        changed = any(not th.equal(old, new) for old, new in zip(before[agent_id], agent.policy.parameters(), strict=True))
        assert changed == (agent_id == "listener_0")


def test_inputs_hold_only_own_observation_and_inbox_of_detached_numpy_messages():
    team = _team(CountingEnv, n_envs=1)
    collect_rollout(team)
    assert isinstance(team.router.messages, np.ndarray)
    for index, (_agent_id, agent) in enumerate(team.agents.items()):
        buffer = agent.rollout_buffer
        assert set(buffer.observations) == {"obs", "inbox"}
        active = buffer.active[:, 0] > 0
        # CountingEnv writes the agent's own index into its observation: nobody sees another agent's obs.
        np.testing.assert_array_equal(buffer.observations["obs"][active, 0, 1], index)
        assert buffer.observations["inbox"].shape[-1] == (len(team.possible_agents) - 1) * team.comm_dim
        assert np.abs(buffer.observations["inbox"]).max() <= 1.0
        # Rewards are the agent's own env reward only (CountingEnv pays 1 per active step, plus a bootstrap on truncation).
        assert np.all(buffer.rewards[~active] == 0.0)


def test_the_centralized_references_are_the_only_exemption_and_nothing_imports_them():
    """CommNet and IC3Net (``sb3_fdmarl.references``) share one network across agents: no other module may use them."""
    graph = _import_graph()
    importers = {name for name, targets in graph.items() if any(t.startswith("sb3_fdmarl.references") for t in targets)}
    assert importers and all(name.startswith("sb3_fdmarl.references") for name in importers)
    for path in (Path(__file__).resolve().parents[1] / "sb3_fdmarl" / "references").glob("*.py"):
        assert "entralized" in path.read_text().split('"""')[1], f"{path.name} does not say it is centralized"
