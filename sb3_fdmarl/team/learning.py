"""How a team learns: ``FDMARL.learn``, the loop of rollouts and updates on any engine."""

import contextlib
import functools
from collections.abc import Iterator
from typing import Self

import torch as th
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_fdmarl.argument_checks import is_integer
from sb3_fdmarl.callbacks import InfluenceRewardCallback
from sb3_fdmarl.team.agent_learner import prepare_update
from sb3_fdmarl.team.ray_engine import RayEngine
from sb3_fdmarl.team.rollout import TeamRollout


@contextlib.contextmanager
def torch_threads(n_threads: int | None) -> Iterator[None]:
    """Run the block with ``n_threads`` torch threads (``None``: as they are), then restore torch's count."""
    previous = th.get_num_threads()
    if n_threads is not None:
        th.set_num_threads(n_threads)
    try:
        yield
    finally:
        th.set_num_threads(previous)


class TeamLearning(TeamRollout):
    """``FDMARL.learn``: rollouts and updates until the budget is spent, the agents' and the team's callbacks."""

    n_threads: int | None

    def _init_callback(self, callback: MaybeCallback) -> BaseCallback:
        if isinstance(callback, list):
            callback = CallbackList(callback)
        elif callback is None:
            callback = CallbackList([])
        elif not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        callback.init_callback(self)  # type: ignore[arg-type]
        return callback

    def learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 100,
        tb_log_name: str = "FDMARL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> Self:
        """
        Train every agent for ``total_timesteps`` env steps (summed over env copies, as in SB3).

        :param callback: team callback(s): SB3 ``BaseCallback`` objects whose ``model`` is this team
        :param log_interval: dump every agent's logs every ``log_interval`` rollouts (SB3 A2C's default 100;
            ``None``: never); the channel diagnostics are computed only for the updates whose logs are dumped
        :param tb_log_name: TensorBoard run name; each agent logs to ``<tb_log_name>_<agent_id>``
        :param reset_num_timesteps: start counting from 0 (False continues a loaded or earlier run)
        :param progress_bar: show SB3's progress bar (tqdm + rich)
        """
        if log_interval is not None and (not is_integer(log_interval) or log_interval < 1):
            raise ValueError(f"log_interval must be None or an integer >= 1, got {log_interval!r}")
        if not is_integer(total_timesteps) or total_timesteps < 0:
            raise ValueError(f"total_timesteps must be an integer >= 0, got {total_timesteps!r}")
        with torch_threads(self.n_threads):
            return self._learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)

    def _learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback,
        log_interval: int | None,
        tb_log_name: str,
        reset_num_timesteps: bool,
        progress_bar: bool,
    ) -> Self:
        if reset_num_timesteps:
            self.num_timesteps = 0
        else:
            total_timesteps += self.num_timesteps
        remote = self.engine if isinstance(self.engine, RayEngine) else None
        agent_callbacks: dict[str, BaseCallback] = {}
        if remote is None:
            agent_callbacks = self._setup_agent_learning(total_timesteps, reset_num_timesteps, tb_log_name, progress_bar)
        else:  # each actor sets its own agent up
            remote.setup_learn(total_timesteps, self.num_timesteps, reset_num_timesteps, tb_log_name, progress_bar)
        team_callback = self._init_callback(callback)
        if reset_num_timesteps or not self._state_ready:
            self._reset_state()
        for agent_callback in agent_callbacks.values():
            agent_callback.on_training_start(locals(), globals())
        team_callback.on_training_start(locals(), globals())

        iteration = 0
        while self.num_timesteps < total_timesteps:
            if remote is not None:
                try:
                    if not self.collect_remote_rollouts(team_callback):
                        break
                    iteration += 1
                    remote.call_all("train", iteration, total_timesteps, log_interval)  # in parallel
                except remote.actor_died_error as error:  # every actor restarts from the last save; on from there
                    self.num_timesteps = remote.restart_from_last_save(self.num_timesteps, error)
                    remote.setup_learn(total_timesteps, self.num_timesteps, False, tb_log_name, False)
                    self._reset_state()
                continue
            if not self.collect_rollouts(agent_callbacks, team_callback):
                break
            iteration += 1
            for agent in self.agents.values():
                prepare_update(agent, iteration, total_timesteps, log_interval)
            self.local_engine.train()

        if remote is not None:
            remote.flush()  # a team callback stopped the training mid-rollout: the last step is stored
            remote.call_all("training_end")
        for agent_callback in agent_callbacks.values():
            agent_callback.on_training_end()
        team_callback.on_training_end()
        return self

    def _setup_agent_learning(
        self, total_timesteps: int, reset_num_timesteps: bool, tb_log_name: str, progress_bar: bool
    ) -> dict[str, BaseCallback]:
        """SB3's ``_setup_learn`` of every agent, each with its influence reward callback (its callbacks returned)."""
        agent_callbacks: dict[str, BaseCallback] = {}
        for index, (agent_id, agent) in enumerate(self.agents.items()):
            agent.num_timesteps = self.num_timesteps
            influence = InfluenceRewardCallback(influence_source=functools.partial(self._precomputed_influence, agent_id))
            _, agent_callbacks[agent_id] = agent._setup_learn(
                total_timesteps - self.num_timesteps,
                CallbackList([influence]),
                reset_num_timesteps=reset_num_timesteps,
                tb_log_name=f"{tb_log_name}_{agent_id}",
                progress_bar=progress_bar and index == 0,
            )
        return agent_callbacks
