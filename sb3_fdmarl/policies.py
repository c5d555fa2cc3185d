"""Dual-head actor-critic policies: SB3's action head plus a message head, a second value head and a MOC."""

import math
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.distributions import MaskableCategoricalDistribution
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_fdmarl.action_influence import INFLUENCE_TARGETS, action_context_dim
from sb3_fdmarl.agent_inputs import (  # noqa: F401 (re-exported)
    ACTION_MASK_KEY,
    INBOX_KEY,
    OBS_KEY,
    check_action_mask_space,
    check_agent_observation_space,
    check_comm_dim,
)
from sb3_fdmarl.argument_checks import check_choice, check_flag
from sb3_fdmarl.comm_options import check_layer_widths
from sb3_fdmarl.factored_actions import FactoredActionNet, check_action_factors
from sb3_fdmarl.learning_aids import listening, resent_message, shuffled_inbox
from sb3_fdmarl.message_decoder import (
    MESSAGE_DECODER_TARGETS,
    check_decoder_observation_space,
    newest_own_frame,
    own_frame_dim,
)
from sb3_fdmarl.message_privacy import received_message
from sb3_fdmarl.moc import ModelOfOtherCommunication


class CommActorCriticPolicy(ActorCriticPolicy):
    """
    Actor-critic policy of one communicating agent (FD-MARL, paper Fig. 3).

    The env action head, the env value head, ``forward``, ``evaluate_actions``, ``predict`` and
    ``predict_values`` are SB3's own. Beside them sit a message head (a diagonal Gaussian over ``comm_dim``
    pre-squash values ``u``; the agent sends ``tanh(u)``) conditioned on the actor latent and the action just
    chosen, a value head for the communication reward, and the agent's model of the others' communication
    (MOC) with its own optimizer.

    :param observation_space: ``Dict(obs=<env observation space>, inbox=Box(-1, 1, (n_others * comm_dim,)))``,
        plus ``action_mask=Box(0, 1, (n_actions,))`` for an env with invalid-action masks (Discrete actions): the
        action head then samples, scores and takes the entropy of sb3-contrib's ``MaskableCategoricalDistribution``
        (the mask is not a feature)
    :param action_space: the env's action space for this agent
    :param lr_schedule: learning-rate schedule of the policy optimizer
    :param comm_dim: message length; 0 builds a plain actor-critic (no channel)
    :param comm_net_arch: hidden layers of the message head
    :param comm_log_std_init: initial log standard deviation of the message distribution
    :param learn_comm_std: whether the message log-std is trained; ``False`` keeps it at ``comm_log_std_init``, a
        fixed-noise channel as in DIAL's training (Foerster et al. 2016, "Learning to Communicate with Deep
        Multi-Agent Reinforcement Learning", Gaussian noise of fixed std on the messages). The influence reward pays
        for spread in the partners' next messages, so a trained std can grow until the sampled messages are mostly
        noise (measured: 1.8-2.4 on grid_meet_v1 16x16 at influence 1.0)
    :param comm_mean_gain: orthogonal-init gain of the message-mean layer (0.01: messages start almost constant;
        about 1: they vary with the input from the start)
    :param message_sees_inbox: whether the message head reads the inbox. ``False``: it reads the actor latent of
        the agent's input with the inbox zeroed (the trunk's own counterfactual pass) and the action just chosen, so a
        message says what its sender sees and does and cannot relay what it heard; the inbox still reaches the
        action head, so my message moves a partner's next message only through the partner's action. With the
        inbox in (the paper's architecture), an influence reward paid for moving the partners' next messages is
        also earned by an echo: measured on TJ easy (three teams trained with positive signalling and listening), a
        ridge regression explains 0.47-0.92 of each car's message from its inbox and at most 0.63 (13 of 15 cars:
        under 0.1) from its own observation (``benchmarks/runners/channel_probe.py``, ``msg<-inbox`` and ``msg<-obs``)
    :param moc_net_arch: hidden layers of the MOC
    :param moc_learning_rate: Adam learning rate of the MOC
    :param message_decoder_net_arch: hidden layers of a decoder from the agent's own sent message back to its own
        observation (the message autoencoder of ``CommA2C(message_autoencoder_coef=...)``; with a window of inputs,
        ``LstmCommPolicy``: the newest one, the step the message is sent in); ``None``: no decoder
    :param message_decoder_target: what the decoder reconstructs: ``"observation"`` (Lin et al. 2021) or
        ``"observation_and_action"``, the observation followed by the encoded action the message was sent with, so
        that the message also says what its sender just did (a message is heard one step late: with the action the
        receiver knows where the sender is now, not only where it was)
    :param influence_target: what the MOC predicts, set by ``CommA2C(influence_target=...)``: ``"message"`` (the
        partners' next messages, eq. (2)) or ``"action"`` (each partner's message two steps later given the messages
        it heard, :mod:`sb3_fdmarl.action_influence`)
    :param action_factors: sizes of the sub-actions a ``Discrete`` action encodes, most significant first (mpe2's
        moving speakers: ``[dim_c, 5]`` for ``say * 5 + move``): the action head is then one categorical per factor
        (:class:`~sb3_fdmarl.factored_actions.FactoredActionNet`, as SB3's ``MultiCategoricalDistribution``), and
        what it learns about one sub-action carries over every value of the others; ``None``: one flat categorical
    :param window: number of past inputs the features extractor sees (1 for MLP trunks)
    :param kwargs: forwarded to ``ActorCriticPolicy``
    """

    default_window = 1

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        comm_dim: int = 8,
        comm_net_arch: list[int] | None = None,
        comm_log_std_init: float = 0.0,
        learn_comm_std: bool = True,
        comm_mean_gain: float = 0.01,
        message_sees_inbox: bool = True,
        moc_net_arch: list[int] | None = None,
        moc_learning_rate: float = 1e-3,
        message_decoder_net_arch: list[int] | None = None,
        message_decoder_target: str = "observation",
        influence_target: str = "message",
        action_factors: list[int] | None = None,
        window: int | None = None,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        **kwargs: Any,
    ):
        self.n_other_agents = check_agent_observation_space(observation_space, comm_dim)
        if kwargs.get("net_arch") is not None:
            check_layer_widths("net_arch", kwargs["net_arch"], allow_dict=True)
        for name, widths in (
            ("comm_net_arch", comm_net_arch),
            ("moc_net_arch", moc_net_arch),
            ("message_decoder_net_arch", message_decoder_net_arch),
        ):
            if widths is not None:
                check_layer_widths(name, widths)
        self.comm_dim = comm_dim
        self.comm_net_arch = [64] if comm_net_arch is None else list(comm_net_arch)
        self.comm_log_std_init = comm_log_std_init
        self.learn_comm_std = check_flag("learn_comm_std", learn_comm_std)
        self.comm_mean_gain = comm_mean_gain
        self.message_sees_inbox = check_flag("message_sees_inbox", message_sees_inbox)
        self.moc_net_arch = [64, 64] if moc_net_arch is None else list(moc_net_arch)
        self.moc_learning_rate = moc_learning_rate
        self.message_decoder_net_arch = None if message_decoder_net_arch is None else list(message_decoder_net_arch)
        self.message_decoder_target = check_choice("message_decoder_target", message_decoder_target, MESSAGE_DECODER_TARGETS)
        self.influence_target = check_choice("influence_target", influence_target, INFLUENCE_TARGETS)
        self.action_factors = None if action_factors is None else check_action_factors(action_factors, action_space)
        self.window = self.default_window if window is None else int(window)
        if self.window < 1:
            raise ValueError(f"window must be >= 1, got {self.window}")
        if self.message_decoder_net_arch is not None:
            check_decoder_observation_space(observation_space.spaces[OBS_KEY])
        check_action_mask_space(observation_space, action_space)
        self.comm_dist = DiagGaussianDistribution(comm_dim) if comm_dim > 0 else None
        self.action_encoding_dim = get_flattened_obs_dim(action_space)
        super().__init__(
            observation_space, action_space, lr_schedule, features_extractor_class=features_extractor_class, **kwargs
        )

    @property
    def has_channel(self) -> bool:
        return self.comm_dim > 0

    @property
    def has_action_mask(self) -> bool:
        return ACTION_MASK_KEY in self.observation_space.spaces  # type: ignore[attr-defined]

    def make_features_extractor(self) -> BaseFeaturesExtractor:
        """SB3's features extractor, built on the inputs without the action mask (the mask is not a feature)."""
        if not self.has_action_mask:
            return super().make_features_extractor()
        inputs = {key: space for key, space in self.observation_space.spaces.items() if key != ACTION_MASK_KEY}  # type: ignore[attr-defined]
        return self.features_extractor_class(spaces.Dict(inputs), **self.features_extractor_kwargs)

    def _action_distribution(self, latent_pi: th.Tensor, obs: PyTorchObs) -> Distribution:
        """The action distribution, masked by the input's action mask where the agent has one."""
        if not self.has_action_mask:
            return self._get_action_dist_from_latent(latent_pi)
        assert isinstance(obs, dict)
        masked = MaskableCategoricalDistribution(int(self.action_space.n))  # type: ignore[attr-defined]
        masked.proba_distribution(self.action_net(latent_pi))
        masked.apply_masking(obs[ACTION_MASK_KEY] > 0.5)
        return masked

    def get_distribution(self, obs: PyTorchObs) -> Distribution:
        """SB3's ``get_distribution``, masked where the agent has an action mask."""
        features = super(ActorCriticPolicy, self).extract_features(obs, self.pi_features_extractor)
        return self._action_distribution(self.mlp_extractor.forward_actor(features), obs)

    @property
    def has_moc(self) -> bool:
        return self.comm_dim > 0 and self.n_other_agents > 0

    def _build(self, lr_schedule: Schedule) -> None:
        super()._build(lr_schedule)
        if self.action_factors is not None:
            self.action_net = FactoredActionNet(self.mlp_extractor.latent_dim_pi, self.action_factors)
            if self.ortho_init:
                self.action_net.apply(lambda module: self.init_weights(module, gain=0.01))  # SB3's action-net gain
        self.moc: ModelOfOtherCommunication | None = None
        self.message_decoder: nn.Sequential | None = None
        if self.has_channel:
            assert self.comm_dist is not None
            latent_dim_pi = self.mlp_extractor.latent_dim_pi
            self.comm_latent_net = nn.Sequential(
                *create_mlp(latent_dim_pi + self.action_encoding_dim, -1, self.comm_net_arch, self.activation_fn)
            )
            comm_latent_dim = self.comm_net_arch[-1] if self.comm_net_arch else latent_dim_pi + self.action_encoding_dim
            self.comm_net, self.comm_log_std = self.comm_dist.proba_distribution_net(
                latent_dim=comm_latent_dim, log_std_init=self.comm_log_std_init
            )
            self.comm_log_std.requires_grad_(self.learn_comm_std)
            self.comm_value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
            if self.message_decoder_net_arch is not None:
                target_dim = own_frame_dim(self.observation_space.spaces[OBS_KEY], self.window)  # type: ignore[attr-defined]
                if self.message_decoder_target == "observation_and_action":
                    target_dim += self.action_encoding_dim
                self.message_decoder = nn.Sequential(
                    *create_mlp(self.comm_dim, target_dim, self.message_decoder_net_arch, self.activation_fn)
                )
            if self.ortho_init:
                self.comm_latent_net.apply(lambda module: self.init_weights(module, gain=np.sqrt(2)))
                self.comm_net.apply(lambda module: self.init_weights(module, gain=self.comm_mean_gain))
                self.comm_value_net.apply(lambda module: self.init_weights(module, gain=1.0))
        if self.has_moc:
            moc_features_dim = self.features_dim
            if self.influence_target == "action":  # conditioned on each partner's context (action_influence)
                moc_features_dim = action_context_dim(self.features_dim, self.comm_dim, self.n_other_agents)
            self.moc = ModelOfOtherCommunication(
                moc_features_dim,
                self.comm_dim,
                self.n_other_agents,
                net_arch=self.moc_net_arch,
                activation_fn=self.activation_fn,
            )
        # The MOC is trained by its own optimizer only: the policy optimizer must not see its parameters.
        self.optimizer = self.optimizer_class(self.policy_parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        self.moc_optimizer = th.optim.Adam(self.moc.parameters(), lr=self.moc_learning_rate) if self.moc is not None else None

    def set_training_mode(self, mode: bool) -> None:
        """SB3's train/eval switch, skipped when the policy is in ``mode`` already (the switch visits every module)."""
        if self.training != mode:
            super().set_training_mode(mode)

    def policy_parameters(self) -> list[nn.Parameter]:
        """Parameters trained by the policy optimizer (everything but the MOC)."""
        moc_ids = {id(p) for p in self.moc.parameters()} if self.moc is not None else set()
        return [p for p in self.parameters() if id(p) not in moc_ids]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            dict(
                comm_dim=self.comm_dim,
                comm_net_arch=self.comm_net_arch,
                comm_log_std_init=self.comm_log_std_init,
                learn_comm_std=self.learn_comm_std,
                comm_mean_gain=self.comm_mean_gain,
                message_sees_inbox=self.message_sees_inbox,
                moc_net_arch=self.moc_net_arch,
                moc_learning_rate=self.moc_learning_rate,
                message_decoder_net_arch=self.message_decoder_net_arch,
                message_decoder_target=self.message_decoder_target,
                influence_target=self.influence_target,
                action_factors=self.action_factors,
                window=self.window,
                share_features_extractor=self.share_features_extractor,  # SB3 leaves it out
            )
        )
        return data

    def _latents(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        features = self.extract_features(obs)
        if self.share_features_extractor:
            return self.mlp_extractor(features)
        pi_features, vf_features = features
        return self.mlp_extractor.forward_actor(pi_features), self.mlp_extractor.forward_critic(vf_features)

    def _message_latent(self, obs: PyTorchObs, latent_pi: th.Tensor) -> th.Tensor:
        """The actor latent the message head reads: ``latent_pi``, or that of ``obs`` with the inbox zeroed."""
        if self.message_sees_inbox or self.n_other_agents == 0:
            return latent_pi
        assert isinstance(obs, dict)
        return self._latents(dict(obs, **{INBOX_KEY: th.zeros_like(obs[INBOX_KEY])}))[0]

    def _encoded_actions(self, actions: th.Tensor, batch_size: int) -> th.Tensor:
        """The actions as the message head reads them (one-hot for ``Discrete``), ``(batch, action_encoding_dim)``."""
        encoded = preprocess_obs(actions, self.action_space)
        assert isinstance(encoded, th.Tensor)
        return encoded.float().reshape(batch_size, -1)

    def _message_distribution_from_latent(self, latent_pi: th.Tensor, actions: th.Tensor) -> DiagGaussianDistribution:
        assert self.comm_dist is not None
        comm_latent = self.comm_latent_net(th.cat([latent_pi, self._encoded_actions(actions, len(latent_pi))], dim=1))
        return self.comm_dist.proba_distribution(self.comm_net(comm_latent), self.comm_log_std)

    def forward_with_messages(
        self, obs: PyTorchObs, deterministic: bool = False
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor | None, th.Tensor | None, th.Tensor | None]:
        """
        Act and speak: sample the env action, then the message given that action.

        :return: actions, values, action log-probs, pre-squash messages ``u``, comm values, message log-probs
            (the last three are ``None`` when ``comm_dim == 0``)
        """
        latent_pi, latent_vf = self._latents(obs)
        values = self.value_net(latent_vf)
        distribution = self._action_distribution(latent_pi, obs)
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        messages = comm_values = comm_log_prob = None
        if self.has_channel:
            message_distribution = self._message_distribution_from_latent(self._message_latent(obs, latent_pi), actions)
            messages = message_distribution.get_actions(deterministic=deterministic)
            comm_log_prob = message_distribution.log_prob(messages)
            comm_values = self.comm_value_net(latent_vf)
        actions = actions.reshape((-1, *self.action_space.shape))  # type: ignore[misc]
        return actions, values, log_prob, messages, comm_values, comm_log_prob

    def evaluate_actions_and_messages(
        self, obs: PyTorchObs, actions: th.Tensor, messages: th.Tensor | None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor | None, th.Tensor | None, th.Tensor | None, th.Tensor | None]:
        """
        Evaluate stored actions and pre-squash messages under the current policy.

        :return: values, action log-probs, action entropy, comm values, message log-probs, message entropy
        """
        latent_pi, latent_vf = self._latents(obs)
        distribution = self._action_distribution(latent_pi, obs)
        log_prob = distribution.log_prob(actions)
        values = self.value_net(latent_vf)
        entropy = distribution.entropy()
        comm_values = comm_log_prob = comm_entropy = None
        if self.has_channel:
            assert messages is not None
            message_distribution = self._message_distribution_from_latent(self._message_latent(obs, latent_pi), actions)
            comm_log_prob = message_distribution.log_prob(messages)
            comm_entropy = message_distribution.entropy()
            comm_values = self.comm_value_net(latent_vf)
        return values, log_prob, entropy, comm_values, comm_log_prob, comm_entropy

    def message_distribution(self, obs: PyTorchObs, actions: th.Tensor) -> DiagGaussianDistribution:
        """Distribution of the pre-squash message given the inputs and the chosen action."""
        latent_pi, _ = self._latents(obs)
        return self._message_distribution_from_latent(self._message_latent(obs, latent_pi), actions)

    def message_reconstruction_error(
        self,
        obs: PyTorchObs,
        actions: th.Tensor,
        messages: th.Tensor,
        channel: tuple[float, float] = (math.inf, 0.0),
    ) -> th.Tensor:
        """
        How well the agent's own decoder recovers its own observation (and, by ``message_decoder_target``, the
        encoded action) from the message it sent: the mean squared error per step. The sent message is the stored
        pre-squash sample ``u``; the gradient reaches the message mean and standard deviation as through
        ``u = mean + std * noise`` with the noise held fixed (:func:`resent_message`).

        :param obs: the agent's inputs
        :param actions: the actions taken
        :param messages: the pre-squash messages sent
        :param channel: clip and noise std of the privacy mechanism the decoder hears through
            (:func:`~sb3_fdmarl.message_privacy.received_message`; the default: none)
        :return: ``(batch,)``
        """
        assert isinstance(obs, dict) and self.message_decoder is not None
        distribution = self.message_distribution(obs, actions).distribution
        sent = received_message(resent_message(messages, distribution.mean, distribution.stddev), *channel)
        target = newest_own_frame(obs[OBS_KEY], self.observation_space.spaces[OBS_KEY], self.window)  # type: ignore[attr-defined]
        if self.message_decoder_target == "observation_and_action":
            target = th.cat([target, self._encoded_actions(actions, len(target))], dim=1)
        return ((self.message_decoder(sent) - target) ** 2).mean(-1)

    def listening(
        self, obs: PyTorchObs, counterfactual: str = "zero", mask: th.Tensor | None = None
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        How much the inbox moves the action distribution: TV distance to the distribution with a counterfactual
        inbox (that pass without gradient), and which steps heard anything. Discrete action spaces only.

        :param counterfactual: ``"zero"`` (the inbox zeroed) or ``"shuffle"``
            (:func:`~sb3_fdmarl.learning_aids.shuffled_inbox`: content from other steps of this batch)
        :param mask: ``(batch,)``, 1 for the steps the shuffle draws from (all when ``None``)
        :return: ``(batch,)`` distances and ``(batch,)`` float flags
        """
        assert isinstance(obs, dict)
        inbox = obs[INBOX_KEY]
        baseline = th.zeros_like(inbox) if counterfactual == "zero" else shuffled_inbox(inbox, self.comm_dim, mask)
        probs = self.get_distribution(obs).distribution.probs  # type: ignore[union-attr]
        with th.no_grad():
            baseline_probs = self.get_distribution(dict(obs, **{INBOX_KEY: baseline})).distribution.probs  # type: ignore[union-attr]
        heard = (inbox != 0).flatten(1).any(1).float()
        return listening(probs, baseline_probs), heard

    def moc_features(self, obs: PyTorchObs) -> th.Tensor:
        """Actor features of the inputs, the MOC's conditioning (detach them before use as a target)."""
        return super(ActorCriticPolicy, self).extract_features(obs, self.pi_features_extractor)

    def predict_all_values(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor | None]:
        """Env value and comm value (``None`` without a channel) of the given inputs."""
        _, latent_vf = self._latents(obs)
        comm_values = self.comm_value_net(latent_vf) if self.has_channel else None
        return self.value_net(latent_vf), comm_values

    def predict_with_message(
        self, observation: dict[str, np.ndarray], deterministic: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """
        Like ``predict`` but also return the message to send (squashed, in [-1, 1]).

        :param observation: one agent input (``{"obs": ..., "inbox": ...}``), batched or not
        :return: env actions and messages (``None`` when ``comm_dim == 0``)
        """
        self.set_training_mode(False)
        obs_tensor, vectorized = self.obs_to_tensor(observation)
        with th.no_grad():
            actions, _, _, messages, _, _ = self.forward_with_messages(obs_tensor, deterministic=deterministic)
        actions_np = actions.cpu().numpy().reshape((-1, *self.action_space.shape))  # type: ignore[arg-type, misc]
        if isinstance(self.action_space, spaces.Box):
            actions_np = np.clip(actions_np, self.action_space.low, self.action_space.high)
        messages_np = None if messages is None else th.tanh(messages).cpu().numpy()
        if not vectorized:
            actions_np = actions_np.squeeze(axis=0)
            messages_np = None if messages_np is None else messages_np.squeeze(axis=0)
        return actions_np, messages_np


MlpCommPolicy = CommActorCriticPolicy
