"""
:class:`CommNet` and :class:`IC3Net`: centralized communication references trained by one actor-critic loop.

**Centralized by construction**: one network (:class:`~sb3_fdmarl.references.comm_network.CommNetwork`) acts for
every agent, reads every agent's observation and reward, and backpropagates through the messages. They are the
paper's baselines, here so that a decentralized team can be judged beside them, not part of the decentralized
method.

The loop follows IC3Net's ``Trainer`` (REINFORCE with a learned baseline, as its ``compute_grad``): per update, a
rollout of ``n_steps`` lock-step env steps of ``n_envs`` copies (on Traffic Junction, whose copies all end at
``max_steps`` together, ``n_steps = max_steps`` makes every rollout whole episodes, as IC3Net's); every agent's
return mixes the team's return and its own (``mean_ratio``: 1 is CommNet's cooperative return, the mean over the
agent slots of their summed rewards; 0 is IC3Net's individualized reward, each agent's own return, which ends with
its life); advantage = return - value (not normalised); loss = (sum over present agents and steps of
``-advantage * log pi``) + ``value_coef`` * (sum of squared value errors) - ``ent_coef`` * entropy, over the
rollout's env steps; RMSprop (``alpha=0.97, eps=1e-6``). The LSTM state is detached every ``detach_gap`` steps. An
episode's end is final (no bootstrap: Traffic Junction's time limit is part of the task, as IC3Net treats it); a
rollout cut inside an episode bootstraps from the values at its last observation.

Where this differs from IC3Net's code: the batch is one rollout of ``n_envs`` copies (IC3Net sums gradients over
16 processes x 500 env steps); a car slot's LSTM state and gate are reset when a new car takes the slot (IC3Net
keeps the slot's state).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch as th
from gymnasium import spaces
from pettingzoo import ParallelEnv
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import Logger, configure
from torch.distributions import Categorical

from sb3_fdmarl.envs.batched import BatchedParallelEnv, batched_env
from sb3_fdmarl.references.comm_network import CommNetwork, fresh_slots, restart_slots, stack_agents
from sb3_fdmarl.references.returns import mixed_returns

EnvFn = Callable[[], ParallelEnv]


def shared_spaces(env: ParallelEnv) -> tuple[int, int]:
    """
    The flat observation size and the number of actions that every agent of ``env`` shares.

    :raises ValueError: if agents differ in their spaces, or a space is not a flat ``Box`` / ``Discrete``
    """
    agents = list(env.possible_agents)
    obs_space, action_space = env.observation_space(agents[0]), env.action_space(agents[0])
    for agent in agents[1:]:
        if env.observation_space(agent) != obs_space or env.action_space(agent) != action_space:
            raise ValueError(
                f"agent {agent!r} has spaces {env.observation_space(agent)} / {env.action_space(agent)}, agent "
                f"{agents[0]!r} {obs_space} / {action_space}: one shared network needs every agent to have the same"
            )
    if not isinstance(obs_space, spaces.Box) or len(obs_space.shape) != 1:
        raise ValueError(f"observation space {obs_space}: the references take flat Box observations")
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(f"action space {action_space}: the references take Discrete actions")
    return int(obs_space.shape[0]), int(action_space.n)


class CentralizedCommTrainer:
    """
    The actor-critic loop of the centralized references (see the module docstring); use :class:`CommNet` or
    :class:`IC3Net`.

    :param env_fn: a callable returning one PettingZoo ``ParallelEnv`` copy (every agent with the same spaces)
    :param n_envs: env copies stepped in lock-step
    :param n_steps: env steps per copy per update (on Traffic Junction: the episode length, for whole episodes)
    :param learning_rate: RMSprop learning rate (IC3Net's ``lrate``)
    :param gamma: discount (IC3Net's default: 1)
    :param mean_ratio: weight of the team's return in every agent's return (1: cooperative; 0: individualized)
    :param value_coef: weight of the value loss (IC3Net's ``value_coeff``)
    :param ent_coef: weight of the entropy bonus (IC3Net's ``entr``: 0)
    :param detach_gap: the LSTM state is detached every this many steps (IC3Net's ``detach_gap``)
    :param hidden_size: hidden state size
    :param comm_passes: communication passes per step
    :param recurrent: LSTM cell (IC3Net's ``--recurrent``)
    :param gated: a learned gate per agent (IC3Net's hard attention)
    :param seed: seeds torch and the env copies (copy ``i`` with ``seed + i``)
    :param verbose: 1 prints SB3's logger table every ``log_interval`` updates
    :param log_interval: updates between two logger dumps
    """

    name = "centralized"
    fixed_settings: tuple[str, ...] = ()
    """settings a subclass sets itself (not taken back from a saved file)"""

    def __init__(
        self,
        env_fn: EnvFn,
        n_envs: int = 16,
        n_steps: int = 20,
        learning_rate: float = 1e-3,
        gamma: float = 1.0,
        mean_ratio: float = 1.0,
        value_coef: float = 0.01,
        ent_coef: float = 0.0,
        detach_gap: int = 10,
        hidden_size: int = 128,
        comm_passes: int = 1,
        recurrent: bool = True,
        gated: bool = False,
        seed: int | None = None,
        verbose: int = 0,
        log_interval: int = 100,
    ) -> None:
        for name, value in (("n_envs", n_envs), ("n_steps", n_steps), ("detach_gap", detach_gap)):
            if value < 1:
                raise ValueError(f"{name}={value} must be >= 1")
        if not 0.0 <= mean_ratio <= 1.0:
            raise ValueError(f"mean_ratio={mean_ratio} must be in [0, 1]")
        self.config: dict[str, Any] = dict(
            n_envs=n_envs, n_steps=n_steps, learning_rate=learning_rate, gamma=gamma, mean_ratio=mean_ratio,
            value_coef=value_coef, ent_coef=ent_coef, detach_gap=detach_gap, hidden_size=hidden_size,
            comm_passes=comm_passes, recurrent=recurrent, gated=gated, seed=seed,
        )  # fmt: skip
        self.env_fn, self.n_envs, self.n_steps, self.seed = env_fn, n_envs, n_steps, seed
        self.verbose, self.log_interval = verbose, log_interval
        if seed is not None:
            th.manual_seed(seed)
        self.envs: list[ParallelEnv] = [env_fn() for _ in range(n_envs)]
        self.obs_dim, self.n_actions = shared_spaces(self.envs[0])
        self.vec_env: BatchedParallelEnv = batched_env(self.envs)
        self.possible_agents = list(self.vec_env.possible_agents)
        self.network = CommNetwork(self.obs_dim, self.n_actions, hidden_size, comm_passes, recurrent, gated)
        self.optimizer = th.optim.RMSprop(self.network.parameters(), lr=learning_rate, alpha=0.97, eps=1e-6)
        self.num_timesteps = 0
        self.n_updates = 0
        self.logger: Logger = configure(None, ["stdout"] if verbose else [])
        self._state_ready = False

    # ----------------------------------------------------------------------------------------- the SB3 surface
    def get_env(self) -> None:
        """No VecEnv (SB3 callbacks read it): the copies are :attr:`envs`."""
        return None

    def learn(self, total_timesteps: int, callback: BaseCallback | list[BaseCallback] | None = None) -> CentralizedCommTrainer:
        """
        Train for ``total_timesteps`` env steps (summed over the copies), in whole rollouts.

        :param total_timesteps: env steps to train for, counted from this call
        :param callback: SB3 callbacks: ``on_step`` after every lock-step env step (``ArrivalCurriculumCallback``
            works as on a team), ``on_rollout_end`` before each update
        :return: this trainer
        """
        if total_timesteps < 0:
            raise ValueError(f"total_timesteps={total_timesteps} must be >= 0")
        callbacks = callback if isinstance(callback, BaseCallback) else CallbackList(list(callback or []))
        callbacks.init_callback(self)  # type: ignore[arg-type]
        if not self._state_ready:
            self._reset_state()
        end = self.num_timesteps + total_timesteps
        callbacks.on_training_start({"total_timesteps": total_timesteps, "self": self}, {})
        while self.num_timesteps < end:
            callbacks.on_rollout_start()
            loss_terms = self._collect_rollout(callbacks)
            if loss_terms is None:
                break
            callbacks.on_rollout_end()
            self._update(*loss_terms)
        callbacks.on_training_end()
        return self

    # ----------------------------------------------------------------------------------------------- rollouts
    def _reset_state(self) -> None:
        reset = self.vec_env.reset(seed=self.seed)
        self._obs = stack_agents(reset.observations, self.possible_agents)
        self._present = th.as_tensor(reset.present.T.copy())
        self._state = self.network.initial_state(self.n_envs, len(self.possible_agents))
        self._speaking = self._silent()
        self._state_ready = True

    def _silent(self) -> th.Tensor:
        """IC3Net's gate at an episode's start: closed; without a gate, always open."""
        shape = (self.n_envs, len(self.possible_agents))
        return th.zeros(shape, dtype=th.bool) if self.network.gated else th.ones(shape, dtype=th.bool)

    def _collect_rollout(self, callbacks: BaseCallback) -> tuple[th.Tensor, ...] | None:
        """One rollout with the graph kept for the update; ``None`` when a callback stops training."""
        log_probs, entropies, values, rewards, acting, life_goes_on, episode_goes_on = [], [], [], [], [], [], []
        hidden, cell = self._state[0].detach(), self._state[1].detach()
        for step in range(self.n_steps):
            out = self.network(self._obs, self._present, self._speaking, (hidden, cell))
            action_dist = Categorical(logits=out.action_logits)
            actions = action_dist.sample()
            log_prob, entropy = action_dist.log_prob(actions), action_dist.entropy()
            gates = None
            if out.gate_logits is not None:
                gate_dist = Categorical(logits=out.gate_logits)
                gates = gate_dist.sample()
                log_prob, entropy = log_prob + gate_dist.log_prob(gates), entropy + gate_dist.entropy()
            env_actions = actions.numpy()
            result = self.vec_env.step({agent: env_actions[:, i] for i, agent in enumerate(self.possible_agents)})
            ended = th.as_tensor(result.episode_ended)
            next_present = th.as_tensor(result.present.T.copy())
            fresh = fresh_slots(result)
            log_probs.append(log_prob)
            entropies.append(entropy)
            values.append(out.values)
            rewards.append(th.as_tensor(result.rewards.T.copy()))
            acting.append(self._present.float())
            life_goes_on.append((next_present & ~fresh).float())
            episode_goes_on.append((~ended).float())
            hidden, cell = restart_slots(out.state, fresh)
            if (step + 1) % self.config["detach_gap"] == 0:
                hidden, cell = hidden.detach(), cell.detach()
            speaking = gates.bool() if gates is not None else th.ones_like(next_present)
            self._speaking = th.where(fresh, self._silent(), speaking)
            self._obs, self._present = stack_agents(result.observations, self.possible_agents), next_present
            self.num_timesteps += self.n_envs
            if not callbacks.on_step():
                self._state = (hidden.detach(), cell.detach())
                return None
        self._state = (hidden.detach(), cell.detach())
        with th.no_grad():
            last_values = self.network(self._obs, self._present, self._speaking, self._state).values
        returns = mixed_returns(
            th.stack(rewards), th.stack(life_goes_on), th.stack(episode_goes_on), last_values, self._present.float(),
            gamma=self.config["gamma"], mean_ratio=self.config["mean_ratio"],
        )  # fmt: skip
        return th.stack(log_probs), th.stack(entropies), th.stack(values), returns, th.stack(acting)

    def _update(
        self, log_probs: th.Tensor, entropies: th.Tensor, values: th.Tensor, returns: th.Tensor, acting: th.Tensor
    ) -> None:
        advantages = (returns - values).detach()
        n_env_steps = self.n_steps * self.n_envs
        policy_loss = -(advantages * log_probs * acting).sum() / n_env_steps
        value_loss = ((values - returns).pow(2) * acting).sum() / n_env_steps
        entropy = (entropies * acting).sum() / n_env_steps
        loss = policy_loss + self.config["value_coef"] * value_loss - self.config["ent_coef"] * entropy
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        self.n_updates += 1
        self.logger.record("train/policy_loss", policy_loss.item())
        self.logger.record("train/value_loss", value_loss.item())
        self.logger.record("train/entropy", entropy.item())
        self.logger.record("time/total_timesteps", self.num_timesteps)
        if self.verbose and self.n_updates % self.log_interval == 0:
            self.logger.dump(self.num_timesteps)

    # ---------------------------------------------------------------------------------------------- persistence
    def save(self, path: str | Path) -> None:
        """
        Write the network, the optimizer, the step counters and the settings to ``path`` (a ``torch.save`` file of
        tensors and plain values only, loaded with ``weights_only=True``). The env copies' episodes are not saved: a
        loaded trainer starts new ones.
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        th.save(
            dict(
                reference=self.name, config=self.config, network=self.network.state_dict(),
                optimizer=self.optimizer.state_dict(), num_timesteps=self.num_timesteps, n_updates=self.n_updates,
            ),
            path,
        )  # fmt: skip

    @classmethod
    def load(cls, path: str | Path, env_fn: EnvFn, **overrides: Any) -> CentralizedCommTrainer:
        """
        A trainer from :meth:`save`, built on new copies of ``env_fn``.

        :param path: the saved file
        :param env_fn: the env the trainer was trained on (its spaces must match the saved network's)
        :param overrides: settings to change (e.g. ``verbose``)
        :raises ValueError: if the file is not a saved trainer of this class
        """
        if not Path(path).is_file():
            raise FileNotFoundError(f"{path}: no saved {cls.name} trainer there")
        saved = th.load(path, weights_only=True)
        if not isinstance(saved, dict) or saved.get("reference") != cls.name:
            found = saved.get("reference") if isinstance(saved, dict) else type(saved).__name__
            raise ValueError(f"{path} holds {found!r}, not a saved {cls.name} trainer")
        config = {key: value for key, value in saved["config"].items() if key not in cls.fixed_settings}
        trainer = cls(env_fn, **{**config, **overrides})
        trainer.network.load_state_dict(saved["network"])
        trainer.optimizer.load_state_dict(saved["optimizer"])
        trainer.num_timesteps, trainer.n_updates = int(saved["num_timesteps"]), int(saved["n_updates"])
        return trainer


class CommNet(CentralizedCommTrainer):
    """
    CommNet (Sukhbaatar et al. 2016) with IC3Net's Traffic Junction settings (``--commnet --recurrent``): every
    agent hears the mean of the other present agents' hidden states, every agent is trained on the team's return
    (``mean_ratio=1``), no gate. Centralized (see :mod:`sb3_fdmarl.references`).

    :param env_fn: a callable returning one PettingZoo ``ParallelEnv`` copy
    :param kwargs: :class:`CentralizedCommTrainer` settings (``recurrent=False`` is the feed-forward CommNet)
    """

    name = "commnet"
    fixed_settings = ("mean_ratio", "gated")

    def __init__(self, env_fn: EnvFn, **kwargs: Any) -> None:
        super().__init__(env_fn, mean_ratio=1.0, gated=False, **kwargs)


class IC3Net(CentralizedCommTrainer):
    """
    IC3Net (Singh et al. 2019): CommNet's LSTM module with a learned binary gate per agent (its choice at one step
    decides whether its hidden state reaches the others at the next; closed at an episode's start) and
    individualized rewards (``mean_ratio=0``: each agent's advantage holds its own return only). Centralized (see
    :mod:`sb3_fdmarl.references`).

    :param env_fn: a callable returning one PettingZoo ``ParallelEnv`` copy
    :param gated: ``False`` keeps every gate open, as IC3Net's code does on Traffic Junction (``comm_action_one``);
        the model is then CommNet with individualized rewards
    :param kwargs: :class:`CentralizedCommTrainer` settings
    """

    name = "ic3net"
    fixed_settings = ("mean_ratio",)

    def __init__(self, env_fn: EnvFn, gated: bool = True, **kwargs: Any) -> None:
        super().__init__(env_fn, mean_ratio=0.0, gated=gated, **kwargs)
