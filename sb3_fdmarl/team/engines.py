"""How a team runs its agents' networks: one agent at a time (the reference) or stacked groups.

Both engines compute the same thing from each agent's own parameters and data: the rollout decision, the
values, the influence rewards and the update. :class:`LoopEngine` calls every agent's own SB3 methods in turn
and is the readable reference; :class:`StackedEngine` runs agents of one architecture as one batched call per
step (:class:`~sb3_fdmarl.team.stacked_group.StackedGroup`) and leaves the others to a :class:`LoopEngine`.
"""

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.utils import obs_as_tensor

from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.team.stacked_group import StackedGroup
from sb3_fdmarl.team.stacked_networks import stack_key

AgentInputs = dict[str, np.ndarray]
ENGINES = ("stacked", "loop", "ray")  # "ray": sb3_fdmarl.team.ray_engine, built by FDMARL itself


class AgentDecision(NamedTuple):
    """One agent's decision in every env copy (NumPy, first axis ``n_envs``)."""

    actions: np.ndarray
    values: np.ndarray
    log_probs: np.ndarray
    messages: np.ndarray | None  # pre-squash
    comm_values: np.ndarray | None
    comm_log_probs: np.ndarray | None
    sent: np.ndarray | None  # squashed, what leaves the agent


def _numpy(tensor: th.Tensor | None, flat: bool = True) -> np.ndarray | None:
    if tensor is None:
        return None
    array = tensor.cpu().numpy()
    return array.reshape(len(array)) if flat else array


class LoopEngine:
    """
    The reference engine: every agent's own ``CommActorCriticPolicy`` and ``CommA2C`` methods, one agent at a time.

    :param agents: the agents it runs
    """

    def __init__(self, agents: Mapping[str, CommA2C]):
        self.agents = dict(agents)

    def start_rollout(self) -> None:
        pass

    def decide(self, inputs: Mapping[str, AgentInputs], deterministic: bool = False) -> dict[str, AgentDecision]:
        decisions = {}
        for agent_id, agent in self.agents.items():
            with th.no_grad(), agent.random_stream.active():
                try:
                    outputs = agent.policy.forward_with_messages(obs_as_tensor(inputs[agent_id], agent.device), deterministic)
                except ValueError as error:  # e.g. torch's check of NaN distribution parameters
                    raise ValueError(f"the policy of agent {agent_id!r} failed on its input: {error}") from error
            actions, values, log_probs, messages, comm_values, comm_log_probs = outputs
            decisions[agent_id] = AgentDecision(
                actions.cpu().numpy(),
                _numpy(values),  # type: ignore[arg-type]
                _numpy(log_probs),  # type: ignore[arg-type]
                _numpy(messages, flat=False),
                _numpy(comm_values),
                _numpy(comm_log_probs),
                None if messages is None else th.tanh(messages).cpu().numpy(),
            )
        return decisions

    def values(self, inputs: Mapping[str, AgentInputs], needed: set[str]) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
        """Env and comm values ``(n_envs,)`` of (at least) the ``needed`` agents."""
        out = {}
        for agent_id in needed & self.agents.keys():
            agent = self.agents[agent_id]
            with th.no_grad():
                values, comm_values = agent.policy.predict_all_values(obs_as_tensor(inputs[agent_id], agent.device))
            out[agent_id] = (_numpy(values), _numpy(comm_values))
        return out  # type: ignore[return-value]

    def compute_influence(self) -> dict[str, np.ndarray]:
        """Nothing precomputed: each agent's ``InfluenceRewardCallback`` asks its own agent."""
        return {}

    def train(self) -> None:
        for agent in self.agents.values():
            agent.train()


class StackedEngine:
    """
    Agents of one architecture and equal training settings (:func:`stack_key`) run as stacked groups; the
    others (LSTM or CNN trunks, non-Discrete actions) on a :class:`LoopEngine`.

    :param agents: the team's agents, in slot order
    """

    def __init__(self, agents: Mapping[str, CommA2C]):
        members: dict[tuple, list[str]] = {}
        loop_agents = {}
        for agent_id, agent in agents.items():
            key = stack_key(agent)
            if key is None:
                loop_agents[agent_id] = agent
            else:
                members.setdefault(key, []).append(agent_id)
        self.groups = [(ids, StackedGroup([agents[agent_id] for agent_id in ids])) for ids in members.values()]
        self.loop = LoopEngine(loop_agents)
        self._influence: dict[str, np.ndarray] = {}

    @property
    def stacked_agents(self) -> list[str]:
        return [agent_id for ids, _ in self.groups for agent_id in ids]

    def start_rollout(self) -> None:
        for _, group in self.groups:
            group.start_rollout()

    def decide(self, inputs: Mapping[str, AgentInputs], deterministic: bool = False) -> dict[str, AgentDecision]:
        decisions = self.loop.decide(inputs, deterministic)
        for ids, group in self.groups:
            group_inputs = [inputs[agent_id] for agent_id in ids]
            decision = group.decide(group.features(group_inputs), deterministic, group.action_masks(group_inputs))
            actions, values, log_probs = (tensor.numpy() for tensor in decision[:3])
            messages, comm_values, comm_log_probs = (_numpy(tensor, flat=False) for tensor in decision[3:])
            sent = None if decision.messages is None else th.tanh(decision.messages).numpy()
            for k, agent_id in enumerate(ids):
                decisions[agent_id] = AgentDecision(
                    actions[k],
                    values[k],
                    log_probs[k],
                    None if messages is None else messages[k],
                    None if comm_values is None else comm_values[k],
                    None if comm_log_probs is None else comm_log_probs[k],
                    None if sent is None else sent[k],
                )
        return decisions

    def values(self, inputs: Mapping[str, AgentInputs], needed: set[str]) -> dict[str, tuple[np.ndarray, np.ndarray | None]]:
        """Env and comm values of (at least) the ``needed`` agents; a group is evaluated whole or not at all."""
        out = self.loop.values(inputs, needed)
        for ids, group in self.groups:
            if needed.isdisjoint(ids):
                continue
            values, comm_values = group.values(group.features([inputs[agent_id] for agent_id in ids]))
            for k, agent_id in enumerate(ids):
                out[agent_id] = (values[k].numpy(), None if comm_values is None else comm_values[k].numpy())
        return out

    def compute_influence(self) -> dict[str, np.ndarray]:
        """Influence rewards of every stacked agent's full buffer, one batched call per group."""
        self._influence = {}
        for ids, group in self.groups:
            self._influence.update(zip(ids, group.influence(), strict=True))
        return self._influence

    def train(self) -> None:
        for _, group in self.groups:
            group.train()
        self.loop.train()


def make_engine(engine: str, agents: Mapping[str, CommA2C]) -> LoopEngine | StackedEngine:
    """The engine named ``engine`` (``"stacked"`` or ``"loop"``) over ``agents``."""
    if engine == "stacked":
        return StackedEngine(agents)
    if engine == "loop":
        return LoopEngine(agents)
    raise ValueError(f"unknown engine {engine!r}; allowed here: {ENGINES[:2]} (FDMARL builds engine='ray' itself)")
