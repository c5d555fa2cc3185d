"""The networks of a stacked group: its agents' own weights stacked along an agent axis, and the batched forward
calls (decisions, values, message means, MOC) that :mod:`~sb3_fdmarl.team.stacked_group`,
:mod:`~sb3_fdmarl.team.stacked_losses` and :mod:`~sb3_fdmarl.team.stacked_influence` build on."""

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim
from stable_baselines3.common.torch_layers import CombinedExtractor
from torch import nn

from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY, INBOX_KEY, OBS_KEY
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.factored_actions import FactoredActionNet, joint_log_probs
from sb3_fdmarl.moc import LOG_2PI, moc_gaussian
from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.team.stacked_layers import StackedSequential, StackedWeights, is_stackable, linear_signature

MASKED_LOGIT = -1e8
"""Logit of an unavailable action, as sb3-contrib's ``MaskableCategorical`` sets it."""
TRAINING_SETTINGS = (
    "gamma",
    "gae_lambda",
    "ent_coef",
    "vf_coef",
    "normalize_advantage",
    "comm_dim",
    "r_env_weight",
    "comm_coef",
    "comm_ent_coef",
    "comm_vf_coef",
    "n_counterfactuals",
    "n_kl_samples",
    "influence_clip",
    "kl_estimator",
    "moc_gradient_steps",
    "n_steps",
    "positive_signalling_coef",
    "positive_listening_coef",
    "listening_counterfactual",
    "message_autoencoder_coef",
    "influence_target",
    "influence_log_interval",
    "counterfactual_messages",
)
"""Settings that must be equal within a group (learning rates, clips and schedules may differ: they stay per agent)."""


class GroupDecision(NamedTuple):
    """Rollout decision of a group, agents along the first axis: ``(n_agents, n_envs, ...)``."""

    actions: th.Tensor
    values: th.Tensor
    log_probs: th.Tensor
    messages: th.Tensor | None  # pre-squash
    comm_values: th.Tensor | None
    comm_log_probs: th.Tensor | None


def _stackable_modules(policy: CommActorCriticPolicy) -> dict[str, nn.Module]:
    modules: dict[str, nn.Module] = {
        "pi": policy.mlp_extractor.policy_net,
        "vf": policy.mlp_extractor.value_net,
        # a factored head stacks its linear layer; the group forms the joint log-probabilities (action_log_probs)
        "action": policy.action_net.linear if isinstance(policy.action_net, FactoredActionNet) else policy.action_net,
        "value": policy.value_net,
    }
    if policy.has_channel:
        modules.update(comm_latent=policy.comm_latent_net, comm=policy.comm_net, comm_value=policy.comm_value_net)
    if policy.moc is not None and policy.influence_target == "message":  # the action MOC runs agent by agent
        modules["moc"] = policy.moc.net
    if policy.message_decoder is not None:
        modules["decoder"] = policy.message_decoder
    return modules


def _flattening_extractor(extractor: nn.Module) -> bool:
    return isinstance(extractor, CombinedExtractor) and all(
        isinstance(module, nn.Flatten) for module in extractor.extractors.values()
    )


def stack_key(agent: CommA2C) -> tuple | None:
    """
    What agents must share to be stacked, or ``None`` when this agent runs on the loop engine.

    Stacked now: ``MlpCommPolicy`` (window 1) over flat ``Box`` inputs with a ``Discrete`` action space, with or
    without action masks. ``LstmCommPolicy``, CNN extractors and other action spaces use the loop engine.
    """
    policy = agent.policy
    if type(policy) is not CommActorCriticPolicy or policy.window != 1 or not isinstance(agent.action_space, spaces.Discrete):
        return None
    extractors = [policy.pi_features_extractor, policy.vf_features_extractor]
    if not all(_flattening_extractor(extractor) for extractor in extractors):
        return None
    modules = _stackable_modules(policy)
    if not all(is_stackable(module) for module in modules.values()):
        return None
    return (
        repr(agent.observation_space),
        repr(agent.action_space),
        tuple((name, linear_signature(module)) for name, module in modules.items()),
        str(agent.device),
        policy.message_sees_inbox,
        policy.message_decoder_target,
        None if policy.action_factors is None else tuple(policy.action_factors),
        tuple(getattr(agent, name) for name in TRAINING_SETTINGS),
    )


class StackedNetworks:
    """
    The stacked weights and forward calls of agents of one :func:`stack_key` (no optimizer, no training state).

    :param agents: the group's agents, in a fixed order (the agent axis)
    """

    def __init__(self, agents: list[CommA2C]):
        keys = {stack_key(agent) for agent in agents}
        if len(keys) != 1 or None in keys:
            raise ValueError("a stacked group needs agents of one stackable architecture and equal training settings")
        self.agents = agents
        first = agents[0]
        self.n_agents = len(agents)
        assert isinstance(first.observation_space, spaces.Dict)
        self.has_action_mask = first.policy.has_action_mask
        # The order CombinedExtractor concatenates the inputs in; the action mask is not a feature.
        self.obs_keys = [key for key in first.observation_space.spaces if key != ACTION_MASK_KEY]
        widths = [get_flattened_obs_dim(first.observation_space.spaces[key]) for key in self.obs_keys]
        offsets = dict(zip(self.obs_keys, np.cumsum([0, *widths]).tolist(), strict=False))
        inbox_width = widths[self.obs_keys.index(INBOX_KEY)] if INBOX_KEY in self.obs_keys else 0
        self.inbox_columns = slice(offsets.get(INBOX_KEY, 0), offsets.get(INBOX_KEY, 0) + inbox_width)
        own_width = widths[self.obs_keys.index(OBS_KEY)]
        self.own_observation_columns = slice(offsets[OBS_KEY], offsets[OBS_KEY] + own_width)
        self.n_actions = int(first.action_space.n)  # type: ignore[attr-defined]
        self.action_factors = first.policy.action_factors
        self.comm_dim = first.comm_dim
        self.n_other_agents = first.policy.n_other_agents
        self.has_moc = first.policy.moc is not None
        # the group's batched estimate draws policy counterfactuals for eq. (2); any other estimate runs agent by agent
        self.stacks_moc = self.has_moc and first.influence_target == "message" and first.counterfactual_messages == "policy"
        self.message_sees_inbox = first.policy.message_sees_inbox or self.n_other_agents == 0
        self.decoder_reconstructs_action = first.policy.message_decoder_target == "observation_and_action"
        policies = [agent.policy for agent in agents]
        self.nets = {
            name: StackedSequential([_stackable_modules(policy)[name] for policy in policies])
            for name in _stackable_modules(first.policy)
        }
        self.rollout_weights: dict[str, StackedWeights] = {}
        self.rollout_log_std: th.Tensor | None = None
        self.rollout_std = th.empty(0)  # the rollout's message stds (N, 1, d) and their log-density offset (N, 1)
        self.rollout_log_prob_offset = th.empty(0)

    # ------------------------------------------------------------------ weights
    def stack(self, names: list[str]) -> dict[str, StackedWeights]:
        return {name: self.nets[name].stack() for name in names}

    def comm_log_std(self) -> th.Tensor:
        return th.stack([agent.policy.comm_log_std for agent in self.agents]).unsqueeze(1)  # (N, 1, d)

    def start_rollout(self) -> None:
        """
        Stack the agents' current weights for this rollout's no-grad calls (the weights change only in ``train``),
        tanh MLPs in their sigmoid form (:meth:`StackedSequential.stack_sigmoid_form`).
        """
        with th.no_grad():
            self.rollout_weights = {name: net.stack_sigmoid_form() for name, net in self.nets.items()}
            self.rollout_log_std = self.comm_log_std() if self.comm_dim > 0 else None
            if self.rollout_log_std is not None:
                self.rollout_std = self.rollout_log_std.exp()
                # log N(mean + std * noise | mean, std) = -|noise|^2 / 2 + this, per agent
                self.rollout_log_prob_offset = -(self.rollout_log_std.sum(-1) + 0.5 * self.comm_dim * LOG_2PI)

    # ------------------------------------------------------------------ forward
    def features(self, inputs: list[Any]) -> th.Tensor:
        """``(N, batch, features_dim)``: each agent's flattened input keys, as its ``CombinedExtractor`` joins them."""
        parts = [
            np.stack([np.asarray(agent_inputs[key]).reshape(len(agent_inputs[key]), -1) for agent_inputs in inputs])
            for key in self.obs_keys
        ]
        return th.as_tensor(np.concatenate(parts, axis=-1, dtype=np.float32))

    def action_masks(self, inputs: list[Any]) -> th.Tensor | None:
        """``(N, batch, n_actions)`` bool, True where an action is available; ``None`` for agents without masks."""
        if not self.has_action_mask:
            return None
        masks = [th.as_tensor(agent_inputs[ACTION_MASK_KEY]).reshape(-1, self.n_actions) for agent_inputs in inputs]
        return th.stack(masks) > 0.5

    def action_log_probs(self, latent_pi: th.Tensor, weights: dict[str, StackedWeights], masks: th.Tensor | None) -> th.Tensor:
        """Log-probabilities of every action, masked as sb3-contrib's ``MaskableCategoricalDistribution``."""
        logits = self.nets["action"](latent_pi, weights["action"])
        if self.action_factors is not None:
            logits = joint_log_probs(logits, self.action_factors)
        if masks is not None:
            logits = logits.masked_fill(~masks, MASKED_LOGIT)
        return logits.log_softmax(-1)

    def latents(self, x: th.Tensor, weights: dict[str, StackedWeights]) -> tuple[th.Tensor, th.Tensor]:
        return self.nets["pi"](x, weights["pi"]), self.nets["vf"](x, weights["vf"])

    def without_inbox(self, x: th.Tensor) -> th.Tensor:
        """``x`` from :meth:`features` with the inbox columns zeroed."""
        zeroed = x.clone()
        zeroed[..., self.inbox_columns] = 0.0
        return zeroed

    def message_latent(self, x: th.Tensor, latent_pi: th.Tensor, weights: dict[str, StackedWeights]) -> th.Tensor:
        """The actor latent the message head reads (the policy's ``message_sees_inbox``)."""
        return latent_pi if self.message_sees_inbox else self.nets["pi"](self.without_inbox(x), weights["pi"])

    def message_mean(self, latent_pi: th.Tensor, actions: th.Tensor, weights: dict[str, StackedWeights]) -> th.Tensor:
        """Message means given the latent of :meth:`message_latent` and the actions."""
        encoded = nn.functional.one_hot(actions, self.n_actions).float()
        comm_latent = self.nets["comm_latent"](th.cat([latent_pi, encoded], dim=-1), weights["comm_latent"])
        return self.nets["comm"](comm_latent, weights["comm"])

    def decide(self, x: th.Tensor, deterministic: bool = False, masks: th.Tensor | None = None) -> GroupDecision:
        """
        Actions, then messages given the actions, and both values of every agent (no gradient).

        :param x: ``(N, batch, features_dim)`` from :meth:`features`
        :param deterministic: the policies' modes instead of samples
        :param masks: from :meth:`action_masks` (required when the agents have action masks)
        """
        weights = self.rollout_weights
        with th.inference_mode():
            latent_pi, latent_vf = self.latents(x, weights)
            log_p = self.action_log_probs(latent_pi, weights, masks)
            if deterministic:
                actions = log_p.argmax(-1)
            else:  # inverse-CDF sampling: cheaper than building a torch.distributions object
                cumulative = log_p.exp().cumsum(-1)
                # A draw in (0, total] picks the first action whose cumulative probability reaches it: one with
                # probability > 0, so never a masked one, whatever the rounding of the total.
                draw = (1.0 - th.rand(*log_p.shape[:-1], 1)) * cumulative[..., -1:]
                actions = (cumulative < draw).sum(-1)
            log_probs = log_p.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
            values = self.nets["value"](latent_vf, weights["value"]).squeeze(-1)
            messages = comm_values = comm_log_probs = None
            if self.comm_dim > 0:
                assert self.rollout_log_std is not None
                mean = self.message_mean(self.message_latent(x, latent_pi, weights), actions, weights)
                if deterministic:
                    messages, comm_log_probs = mean, self.rollout_log_prob_offset.expand(mean.shape[:-1]).clone()
                else:
                    noise = th.randn_like(mean)
                    messages = th.addcmul(mean, self.rollout_std, noise)
                    comm_log_probs = noise.square_().sum(-1).mul_(-0.5).add_(self.rollout_log_prob_offset)
                comm_values = self.nets["comm_value"](latent_vf, weights["comm_value"]).squeeze(-1)
        return GroupDecision(actions, values, log_probs, messages, comm_values, comm_log_probs)

    def values(self, x: th.Tensor) -> tuple[th.Tensor, th.Tensor | None]:
        """Env values and comm values, ``(N, batch)`` each (no gradient)."""
        weights = self.rollout_weights
        with th.inference_mode():
            latent_vf = self.nets["vf"](x, weights["vf"])
            values = self.nets["value"](latent_vf, weights["value"]).squeeze(-1)
            comm_values = None
            if self.comm_dim > 0:
                comm_values = self.nets["comm_value"](latent_vf, weights["comm_value"]).squeeze(-1)
        return values, comm_values

    def moc(self, features: th.Tensor, own_messages: th.Tensor, weights: StackedWeights) -> tuple[th.Tensor, th.Tensor]:
        """Stacked MOC: ``(N, batch, .)`` inputs to mean and std ``(N, batch, n_other_agents, comm_dim)``."""
        out = self.nets["moc"](th.cat([features, own_messages], dim=-1), weights)
        return moc_gaussian(out, self.n_other_agents, self.comm_dim)
