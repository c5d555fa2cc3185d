"""
The network of CommNet and IC3Net: one module shared by every agent, communicating through hidden states.

**Centralized by construction**: all agents run this one set of parameters, each agent's hidden state is read by the
others, and gradients flow through the communication into every sender. Nothing in :mod:`sb3_fdmarl` outside
:mod:`sb3_fdmarl.references` imports it.

Per env step, for agents ``i`` of one env copy (as IC3Net's ``CommNetMLP`` with ``comm_mode="avg"``)::

    x_i = encoder(o_i)                                   (tanh(encoder(o_i)) without recurrence)
    c_i = C(sum_{j != i, j present and speaking} h_j / max(n_present - 1, 1)),  0 for an absent receiver
    recurrent:     h_i, cell_i = LSTMCell(x_i + c_i, (h_i, cell_i))       (h_j: agent j's hidden state so far)
    feed-forward:  h_i = tanh(x_i + f(h_i) + c_i), starting from h_i = x_i

repeated for ``comm_passes`` passes; then the action logits, the value and (IC3Net) the gate logits are read from
``h_i``. ``n_present`` counts the present agents of the copy (IC3Net's ``alive_mask``); gated-off agents still count
in it, as in IC3Net.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch as th
from torch import nn

from sb3_fdmarl.envs.batched import BatchedStep

COMMUNICATION_MODES = ("live", "zero", "shuffle")


class CommNetOutput(NamedTuple):
    action_logits: th.Tensor
    """``(batch, n_agents, n_actions)``"""
    gate_logits: th.Tensor | None
    """``(batch, n_agents, 2)``: logits of (silent, speak); ``None`` without a gate"""
    values: th.Tensor
    """``(batch, n_agents)``"""
    state: tuple[th.Tensor, th.Tensor]
    """the new ``(hidden, cell)``, each ``(batch, n_agents, hidden_size)`` (``cell`` is zeros without recurrence)"""


def stack_agents(observations: dict[str, np.ndarray], agents: list[str]) -> th.Tensor:
    """``(n_envs, n_agents, obs_dim)`` float32 from per-agent ``(n_envs, *obs_shape)`` arrays, in ``agents`` order."""
    stacked = np.stack([observations[agent] for agent in agents], axis=1)
    return th.as_tensor(stacked, dtype=th.float32).reshape(stacked.shape[0], len(agents), -1)


def fresh_slots(step: BatchedStep) -> th.Tensor:
    """``(n_envs, n_agents)`` bool: the agent slots whose state starts over after ``step`` (a new agent, a new episode)."""
    return th.as_tensor(step.new_life.T.copy()) | th.as_tensor(step.episode_ended).unsqueeze(1)


def restart_slots(state: tuple[th.Tensor, th.Tensor], fresh: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
    """``state`` with the ``fresh`` slots' hidden state and cell set to zero (:meth:`CommNetwork.initial_state`)."""
    keep = (~fresh).float().unsqueeze(-1)
    return state[0] * keep, state[1] * keep


def mean_of_others(sent: th.Tensor, senders: th.Tensor, receivers: th.Tensor, present: th.Tensor) -> th.Tensor:
    """
    What each receiver hears: the sum of the other senders' vectors over the number of the other present agents.

    :param sent: ``(batch, n_agents, size)``, what each agent sends
    :param senders: ``(batch, n_agents)`` float, 1 where an agent's vector reaches the others (present and speaking)
    :param receivers: ``(batch, n_agents)`` float, 1 where an agent hears (present)
    :param present: ``(batch, n_agents)`` float, the present agents (the normaliser counts them)
    :return: ``(batch, n_agents, size)``
    """
    weighted = sent * senders.unsqueeze(-1)
    others = weighted.sum(dim=1, keepdim=True) - weighted  # every sender but the receiver itself
    n_others = (present.sum(dim=1, keepdim=True) - 1.0).clamp(min=1.0)
    return others / n_others.unsqueeze(-1) * receivers.unsqueeze(-1)


class CommNetwork(nn.Module):
    """
    CommNet's shared module (Sukhbaatar et al. 2016), with IC3Net's LSTM and gate (Singh et al. 2019) as options.

    :param obs_dim: size of one agent's flat observation
    :param n_actions: number of discrete actions
    :param hidden_size: size of the hidden state (IC3Net's ``hid_size``: 128 on Traffic Junction)
    :param comm_passes: communication passes per env step (IC3Net's ``comm_passes``: 1)
    :param recurrent: an LSTM cell carries the hidden state across steps (IC3Net's ``--recurrent``)
    :param gated: a gate head: each agent chooses whether its hidden state reaches the others at the next step
    """

    def __init__(
        self,
        obs_dim: int,
        n_actions: int,
        hidden_size: int = 128,
        comm_passes: int = 1,
        recurrent: bool = True,
        gated: bool = False,
    ) -> None:
        super().__init__()
        if comm_passes < 1:
            raise ValueError(f"comm_passes={comm_passes} must be >= 1")
        self.hidden_size, self.comm_passes, self.recurrent, self.gated = hidden_size, comm_passes, recurrent, gated
        self.encoder = nn.Linear(obs_dim, hidden_size)
        self.comm_layers = nn.ModuleList(nn.Linear(hidden_size, hidden_size) for _ in range(comm_passes))
        if recurrent:
            self.cell = nn.LSTMCell(hidden_size, hidden_size)
        else:
            self.update_layers = nn.ModuleList(nn.Linear(hidden_size, hidden_size) for _ in range(comm_passes))
        self.action_head = nn.Linear(hidden_size, n_actions)
        self.value_head = nn.Linear(hidden_size, 1)
        self.gate_head = nn.Linear(hidden_size, 2) if gated else None

    def initial_state(self, batch: int, n_agents: int) -> tuple[th.Tensor, th.Tensor]:
        zeros = th.zeros(batch, n_agents, self.hidden_size)
        return zeros, zeros.clone()

    def forward(
        self,
        obs: th.Tensor,
        present: th.Tensor,
        speaking: th.Tensor,
        state: tuple[th.Tensor, th.Tensor],
        communication: str = "live",
        message_source: th.Tensor | None = None,
    ) -> CommNetOutput:
        """
        One env step of every agent of every copy.

        :param obs: ``(batch, n_agents, obs_dim)``
        :param present: ``(batch, n_agents)`` bool, the agents in the env (absent ones neither send nor hear)
        :param speaking: ``(batch, n_agents)`` bool, the agents whose gate is open (all ``True`` without a gate)
        :param state: ``(hidden, cell)`` from the previous step (:meth:`initial_state` at an episode's start)
        :param communication: ``"live"``; ``"zero"``: nobody hears anything (an intervention for evaluation);
            ``"shuffle"``: sender ``j`` of copy ``b`` sends what agent ``j`` of copy ``message_source[b, j]`` sends
        :param message_source: ``(batch, n_agents)`` long, for ``"shuffle"``
        :return: the step's logits, values and new state
        """
        if communication not in COMMUNICATION_MODES:
            raise ValueError(f"communication={communication!r}; expected one of {COMMUNICATION_MODES}")
        if communication == "shuffle" and message_source is None:
            raise ValueError('communication="shuffle" needs message_source')
        present_f = present.float()
        senders = present_f * speaking.float()
        x = self.encoder(obs)
        hidden, cell = state
        if not self.recurrent:
            x = th.tanh(x)
            hidden = x
        for index in range(self.comm_passes):
            sent = hidden
            if communication == "shuffle":
                assert message_source is not None
                sent = hidden[message_source, th.arange(hidden.shape[1]).expand_as(message_source)]
            heard = mean_of_others(sent, senders, present_f, present_f)
            if communication == "zero":
                heard = th.zeros_like(heard)
            comm = self.comm_layers[index](heard)
            if self.recurrent:
                batch, n_agents, size = x.shape
                new_hidden, new_cell = self.cell(
                    (x + comm).reshape(-1, size), (hidden.reshape(-1, size), cell.reshape(-1, size))
                )
                hidden, cell = new_hidden.view(batch, n_agents, size), new_cell.view(batch, n_agents, size)
            else:
                hidden = th.tanh(x + self.update_layers[index](hidden) + comm)
        gate_logits = self.gate_head(hidden) if self.gate_head is not None else None
        return CommNetOutput(self.action_head(hidden), gate_logits, self.value_head(hidden).squeeze(-1), (hidden, cell))
