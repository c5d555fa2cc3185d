"""CommA2C: SB3's A2C with a message head trained on its own communication reward."""

from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import FloatSchedule

from sb3_fdmarl.action_influence import seeded_generator
from sb3_fdmarl.agent_inputs import check_agent_observation_space, check_comm_dim
from sb3_fdmarl.argument_checks import check_choice, is_integer
from sb3_fdmarl.buffers import CommRolloutBuffer, CommRolloutBufferSamples
from sb3_fdmarl.comm_batches import MocStats
from sb3_fdmarl.comm_losses import LossWeights, comm_a2c_loss
from sb3_fdmarl.comm_options import check_comm_options
from sb3_fdmarl.influence import KLEstimator
from sb3_fdmarl.influence_mixin import InfluenceRewardMixin
from sb3_fdmarl.learning_aids import LearningAidOptions
from sb3_fdmarl.lstm_policy import LstmCommPolicy
from sb3_fdmarl.message_privacy import DECODER_INPUTS, MessagePrivacy, decoder_channel, message_mechanism
from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.random_stream import RandomStream
from sb3_fdmarl.safe_loading import SafeLoadingMixin
from sb3_fdmarl.update_logging import record_update


class CommA2C(InfluenceRewardMixin, SafeLoadingMixin, A2C):
    """
    A2C agent with a learned message channel (one agent of an FD-MARL team).

    The loss is SB3's A2C loss on the env head (env advantage) plus, with a channel, a message policy
    gradient on the comm advantage, a comm value loss and a message entropy bonus. Steps where the agent was
    absent are masked out of every term. The comm reward is ``r_env_weight * r_env`` at collection time;
    :class:`sb3_fdmarl.callbacks.InfluenceRewardCallback` adds ``influence_coef * i`` at rollout end. The MOC
    is trained by its own optimizer on the same rollout.

    Constructor parameters are A2C's plus:

    :param comm_dim: message length (0: independent A2C learner, no channel)
    :param influence_coef: weight of the influence reward; a float or an SB3 schedule of the progress remaining
    :param r_env_weight: weight of the env reward in the communication reward
    :param comm_coef: weight of the message policy-gradient term
    :param comm_ent_coef: entropy coefficient of the message head
    :param comm_vf_coef: weight of the comm value loss
    :param n_counterfactuals: counterfactual messages drawn per step for the influence marginal
    :param n_kl_samples: Monte-Carlo samples per KL estimate
    :param influence_clip: upper clip of each pairwise KL
    :param kl_estimator: ``"mc"`` (exact mixture, Monte Carlo) or ``"moment"`` (moment-matched Gaussian)
    :param moc_gradient_steps: MOC optimizer steps per rollout
    :param positive_signalling_coef: weight of the positive-signalling loss (Eccles et al. 2019; continuous
        messages: "Inductive Bias for Emergent Communication in a Continuous Setting", 2023), see
        :mod:`sb3_fdmarl.learning_aids`; 0 is the paper's configuration
    :param positive_listening_coef: weight of the positive-listening loss (Eccles et al. 2019): minus the TV distance
        between the action distribution with the real inbox and with a counterfactual one (Discrete actions); 0: off
    :param listening_counterfactual: the counterfactual inbox of positive listening: ``"zero"`` (Eccles et al.:
        every slot zeroed, so acting on a partner's presence is paid as much as acting on what it says) or
        ``"shuffle"`` (each heard slot holds a message its sender sent at another step of this agent's batch,
        silent slots stay zero: only acting on the content is paid); the logged ``listening`` diagnostic is
        always against the zeroed inbox, the shuffled one is logged as ``content_listening``
    :param message_dropout: probability that the team trainer zeroes each of this agent's inbox slots in a
        training step (Kim et al. 2019, "Message-Dropout"); never at evaluation
    :param influence_warmup: share of training (by progress) during which the influence coefficient is 0
        (Jaques et al.'s Cleanup runs keep it at 0 for the first 10M of 500M steps)
    :param message_autoencoder_coef: weight of a loss that makes the agent's messages an autoencoding of its own
        observation (Lin et al. 2021, "Learning to Ground Multi-Agent Communication with Autoencoders"): a decoder
        of the agent's own (``policy_kwargs["message_decoder_net_arch"]``, default ``[64]``) reconstructs its own
        observation from the message it sent, and the mean squared error trains decoder and message head; 0: off
    :param influence_target: what the influence reward measures: ``"message"`` (the paper's eq. (2): the change of the
        partners' next messages, :mod:`sb3_fdmarl.influence`) or ``"action"`` (the change of what the partners do,
        seen in their messages two steps later with what they heard held fixed, :mod:`sb3_fdmarl.action_influence`)
    :param counterfactual_messages: where the influence's counterfactual messages come from: ``"policy"`` (the
        paper: the agent's own message policy at the step's input and action) or ``"marginal"`` (messages the agent
        itself sent at other steps of the rollout: a noise-free channel's policy barely varies at one input, so its
        policy counterfactuals stay within the message noise of what it sent)
    :param influence_log_interval: when no loss uses the influence (``comm_coef=0`` or a constant
        ``influence_coef=0``) the influence estimate and the MOC update are skipped; with ``k > 0`` they run on every
        ``k``-th update as a diagnostic (``comm/influence_mean``, ``train/moc_loss``; the MOC then learns from those
        rollouts only); 0: never
    :param message_noise_multiplier: differentially private messages (:mod:`sb3_fdmarl.message_privacy`): each
        message is clipped to L2 norm ``message_clip`` and perturbed by Gaussian noise of std
        ``message_noise_multiplier * 2 * message_clip`` inside the agent, before it leaves; 0: off
    :param message_clip: L2 norm each message is clipped to before the noise (``None``: ``sqrt(comm_dim)``)
    :param message_delta: the delta of the logged ``(epsilon, delta)`` (``privacy/epsilon_*``)
    :param message_decoder_input: what the message autoencoder's decoder is trained on: ``"sent"``, the message before
        the privacy mechanism, or ``"received"``, the message as it leaves the agent (clipped and noised, with fresh
        noise), so that the encoder learns a code that survives the noise; the same without noise
    :param comm_std_final: a message noise that anneals: the std goes geometrically (linear in log-std, by the
        progress of each ``learn`` call) from ``exp(policy_kwargs["comm_log_std_init"])`` to this value, so that
        messages explore early and carry their sender's input precisely later (DIAL, Foerster et al. 2016, trains
        through a fixed channel noise); needs ``policy_kwargs["learn_comm_std"] = False``; None: no annealing
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {  # type: ignore[assignment]
        "MlpCommPolicy": CommActorCriticPolicy,
        "LstmCommPolicy": LstmCommPolicy,
    }
    policy: CommActorCriticPolicy
    rollout_buffer: CommRolloutBuffer

    def __init__(
        self,
        policy: str | type[CommActorCriticPolicy],
        env: GymEnv,
        comm_dim: int = 8,
        influence_coef: float | Schedule = 0.1,
        r_env_weight: float = 1.0,
        comm_coef: float = 1.0,
        comm_ent_coef: float = 0.0,
        comm_vf_coef: float = 0.5,
        n_counterfactuals: int = 16,
        n_kl_samples: int = 16,
        influence_clip: float = 10.0,
        kl_estimator: KLEstimator = "mc",
        moc_gradient_steps: int = 1,
        positive_signalling_coef: float = 0.0,
        positive_listening_coef: float = 0.0,
        listening_counterfactual: str = "zero",
        message_dropout: float = 0.0,
        influence_warmup: float = 0.0,
        message_autoencoder_coef: float = 0.0,
        comm_std_final: float | None = None,
        influence_target: str = "message",
        counterfactual_messages: str = "policy",
        influence_log_interval: int = 0,
        message_noise_multiplier: float = 0.0,
        message_clip: float | None = None,
        message_delta: float = 1e-5,
        message_decoder_input: str = "sent",
        policy_kwargs: dict[str, Any] | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        if isinstance(policy, str) and policy not in self.policy_aliases:
            raise ValueError(
                f"unknown policy {policy!r}; allowed: {sorted(self.policy_aliases)} or a CommActorCriticPolicy class"
            )
        check_comm_options(
            kl_estimator=kl_estimator,
            n_counterfactuals=n_counterfactuals,
            n_kl_samples=n_kl_samples,
            moc_gradient_steps=moc_gradient_steps,
            influence_clip=influence_clip,
            positive_signalling_coef=positive_signalling_coef,
            positive_listening_coef=positive_listening_coef,
            listening_counterfactual=listening_counterfactual,
            message_dropout=message_dropout,
            influence_warmup=influence_warmup,
            message_autoencoder_coef=message_autoencoder_coef,
            comm_std_final=comm_std_final,
            influence_target=influence_target,
            counterfactual_messages=counterfactual_messages,
            influence_log_interval=influence_log_interval,
            learn_comm_std=(policy_kwargs or {}).get("learn_comm_std", True),
        )
        if kwargs.get("use_sde"):
            raise ValueError("use_sde=True is not supported by CommA2C (the team trainer does not resample gSDE noise)")
        self.comm_dim = check_comm_dim(comm_dim)
        self.influence_coef = influence_coef
        self.r_env_weight = r_env_weight
        self.comm_coef = comm_coef
        self.comm_ent_coef = comm_ent_coef
        self.comm_vf_coef = comm_vf_coef
        self.n_counterfactuals = n_counterfactuals
        self.n_kl_samples = n_kl_samples
        self.influence_clip = influence_clip
        self.kl_estimator = kl_estimator
        self.moc_gradient_steps = moc_gradient_steps
        self.positive_signalling_coef = float(positive_signalling_coef)
        self.positive_listening_coef = float(positive_listening_coef)
        self.listening_counterfactual = listening_counterfactual
        self.message_dropout = float(message_dropout)
        self.influence_warmup = float(influence_warmup)
        self.message_autoencoder_coef = float(message_autoencoder_coef)
        self.comm_std_final = None if comm_std_final is None else float(comm_std_final)
        self.influence_target = influence_target
        self.counterfactual_messages = counterfactual_messages
        self.influence_log_interval = int(influence_log_interval)
        self.channel_diagnostics_due = True  # the team sets it False for updates whose logs nobody will dump
        MessagePrivacy(message_noise_multiplier, message_clip, message_delta)  # checked now, built in _setup_model
        self.message_noise_multiplier, self.message_clip, self.message_delta = (
            message_noise_multiplier,
            message_clip,
            message_delta,
        )
        self.message_decoder_input = check_choice("message_decoder_input", message_decoder_input, DECODER_INPUTS)
        self.message_privacy_counts = [0, 0]  # messages sent, most in an episode: what a saved agent keeps
        n_steps = kwargs.get("n_steps", 5)  # A2C's default
        if not is_integer(n_steps) or n_steps < 1:
            raise ValueError(f"n_steps must be an integer >= 1, got {n_steps!r}")
        policy_kwargs = dict(policy_kwargs or {})
        policy_kwargs["comm_dim"] = self.comm_dim
        policy_kwargs["influence_target"] = self.influence_target
        if self.message_autoencoder_coef > 0 and self.comm_dim > 0:
            policy_kwargs.setdefault("message_decoder_net_arch", [64])
        super().__init__(
            policy,
            env,
            policy_kwargs=policy_kwargs,
            rollout_buffer_class=CommRolloutBuffer,
            _init_setup_model=False,
            **kwargs,
        )
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        n_other_agents = check_agent_observation_space(self.observation_space, self.comm_dim)
        self.rollout_buffer_kwargs = dict(self.rollout_buffer_kwargs, comm_dim=self.comm_dim, n_other_agents=n_other_agents)
        super()._setup_model()
        self.influence_coef_schedule = FloatSchedule(self.influence_coef)
        self.influence_generator = seeded_generator(self.seed, self.device)
        self.message_mechanism = message_mechanism(self)
        self.random_stream = RandomStream()  # the agent's own sampling stream (engines run its decisions on it)
        if self.message_autoencoder_coef > 0 and self.comm_dim > 0 and self.policy.message_decoder is None:
            raise ValueError(
                f"message_autoencoder_coef={self.message_autoencoder_coef} needs a message decoder: "
                "policy_kwargs['message_decoder_net_arch'] must be a list of hidden sizes, not None"
            )
        if self.positive_listening_coef > 0 and not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(
                "positive_listening_coef needs a Discrete action space (a TV distance between categoricals), "
                f"got {self.action_space}"
            )

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        super()._update_current_progress_remaining(num_timesteps, total_timesteps)
        if self.comm_std_final is not None and self.comm_dim > 0:
            progress = 1.0 - self._current_progress_remaining
            log_std = (1.0 - progress) * self.policy.comm_log_std_init + progress * np.log(self.comm_std_final)
            with th.no_grad():
                self.policy.comm_log_std.fill_(float(log_std))

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "influence_coef_schedule",
            "channel_diagnostics_due",
            "influence_generator",
            "message_mechanism",
            "random_stream",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        if self.policy.moc_optimizer is not None:
            state_dicts.append("policy.moc_optimizer")
        return state_dicts, variables

    def save(self, *args: Any, **kwargs: Any) -> None:
        if self.message_mechanism is not None:
            self.message_privacy_counts = [self.message_mechanism.messages_sent, self.message_mechanism.most_in_an_episode]
        super().save(*args, **kwargs)

    def outgoing_messages(self, messages: np.ndarray) -> np.ndarray:
        """The messages ``(n, comm_dim)`` as they leave this agent: through its Gaussian mechanism when it has one."""
        return messages if self.message_mechanism is None else self.message_mechanism.release(messages)

    @property
    def learning_aid_options(self) -> LearningAidOptions:
        """The settings of this agent's positive signalling and listening, and whether this update logs diagnostics."""
        return LearningAidOptions(
            self.positive_signalling_coef,
            self.positive_listening_coef,
            self.listening_counterfactual,
            self.channel_diagnostics_due,
        )

    def collect_rollouts(self, *args: Any, **kwargs: Any) -> bool:
        raise RuntimeError(
            "a CommA2C agent does not collect its own rollouts: train it inside a team, "
            "FDMARL(policy, env_fn, ...).learn(...), which steps the shared PettingZoo env"
        )

    def compute_loss(self, data: CommRolloutBufferSamples) -> tuple[th.Tensor, dict[str, float]]:
        """
        Masked A2C loss of both heads on one batch (:func:`~sb3_fdmarl.comm_losses.comm_a2c_loss`); steps with
        ``active == 0`` contribute nothing.

        :return: the loss and its terms (for logging)
        """
        weights = LossWeights(
            self.ent_coef,
            self.vf_coef,
            self.comm_coef,
            self.comm_ent_coef,
            self.comm_vf_coef,
            self.message_autoencoder_coef,
            self.normalize_advantage,
        )
        return comm_a2c_loss(self.policy, data, weights, self.learning_aid_options, decoder_channel(self))

    def train(self) -> None:
        """One A2C gradient step on both heads (masked), after one MOC update."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        moc = self.train_moc()
        for data in self.rollout_buffer.get(batch_size=None):
            loss, terms = self.compute_loss(data)
            if data.active.sum() > 0:
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.policy_parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
        self.record_update(terms, moc)

    def record_update(self, terms: dict[str, float], moc: MocStats | None) -> None:
        """Count one update and log it (:func:`~sb3_fdmarl.update_logging.record_update`)."""
        record_update(self, terms, moc)
