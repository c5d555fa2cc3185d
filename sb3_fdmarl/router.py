"""Message router: the only data path between agents."""

from collections.abc import Sequence

import numpy as np


class MessageRouter:
    """
    Deliver each agent's message with a one-step delay to every other agent, in a fixed slot order.

    The inbox of agent ``k`` is the concatenation, in ``agent_ids`` order without ``k``, of the messages the
    others sent at the previous step; a slot is zero when its sender was absent and at the first step of an
    episode. Messages are copied NumPy arrays: nothing else (no tensor, no parameter) crosses agents.

    :param agent_ids: all agent ids, in slot order
    :param comm_dim: message length
    :param n_envs: number of env copies
    """

    def __init__(self, agent_ids: Sequence[str], comm_dim: int, n_envs: int):
        self.agent_ids = list(agent_ids)
        self.comm_dim = comm_dim
        self.n_envs = n_envs
        self._slot = {agent_id: index for index, agent_id in enumerate(self.agent_ids)}
        self._others = {
            agent_id: np.array([j for j in range(len(self.agent_ids)) if j != index], dtype=np.int64)
            for agent_id, index in self._slot.items()
        }
        self.messages = np.zeros((n_envs, len(self.agent_ids), comm_dim), dtype=np.float32)
        self.present = np.zeros((n_envs, len(self.agent_ids)), dtype=np.float32)

    def inbox(self, agent_id: str) -> np.ndarray:
        """``(n_envs, (n_agents - 1) * comm_dim)`` messages received by ``agent_id``."""
        return self.messages[:, self._others[agent_id]].reshape(self.n_envs, -1)

    def inbox_present(self, agent_id: str) -> np.ndarray:
        """``(n_envs, n_agents - 1)``, 1 for inbox slots that hold a real message."""
        return self.present[:, self._others[agent_id]]

    def post(self, agent_id: str, messages: np.ndarray, sent: np.ndarray) -> None:
        """
        Record the messages ``agent_id`` sends this step.

        :param messages: ``(n_envs, comm_dim)`` values in [-1, 1]
        :param sent: ``(n_envs,)`` bool, False where the agent was absent (its slot becomes zero)
        """
        self.post_all([agent_id], np.asarray(messages)[None], np.asarray(sent)[None])

    def post_all(self, senders: Sequence[str], messages: np.ndarray, sent: np.ndarray) -> None:
        """
        Record the messages several agents send this step, as :meth:`post` for each of them.

        :param senders: the sending agents' ids
        :param messages: ``(len(senders), n_envs, comm_dim)`` values in [-1, 1]
        :param sent: ``(len(senders), n_envs)`` bool, False where a sender was absent (its slot becomes zero)
        """
        messages = np.asarray(messages, dtype=np.float32).reshape(len(senders), self.n_envs, self.comm_dim)
        sent = np.asarray(sent, dtype=bool).reshape(len(senders), self.n_envs)
        for bad, problem in (
            (sent & ~np.isfinite(messages).all(axis=-1), "a non-finite message (NaN or inf)"),
            (sent & (np.abs(messages) > 1.0).any(axis=-1), "a message outside [-1, 1]"),
        ):
            if bad.any():
                sender = int(np.flatnonzero(bad.any(axis=1))[0])
                raise ValueError(
                    f"agent {senders[sender]!r} sent {problem} in env copies {np.flatnonzero(bad[sender]).tolist()}; "
                    "messages must be finite values in [-1, 1]"
                )
        slots = [self._slot[agent_id] for agent_id in senders]
        self.messages[:, slots] = np.where(sent[..., None], messages, 0.0).transpose(1, 0, 2)
        self.present[:, slots] = sent.T

    def clear(self, env_index: int | slice) -> None:
        """Empty every inbox of one env copy, or of a slice of them (a new episode starts there)."""
        self.messages[env_index] = 0.0
        self.present[env_index] = 0.0
