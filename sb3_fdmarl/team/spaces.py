"""What one agent of a team sees and does: its input space and its policy class."""

from collections.abc import Callable

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from stable_baselines3.common.preprocessing import is_image_space, is_image_space_channels_first
from stable_baselines3.common.vec_env import VecTransposeImage

from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY, INBOX_KEY, OBS_KEY
from sb3_fdmarl.comm_a2c import CommA2C
from sb3_fdmarl.input_window import windowed_space
from sb3_fdmarl.policies import CommActorCriticPolicy

EnvFn = Callable[[], ParallelEnv]


def channels_last_image(space: spaces.Space) -> bool:
    """Whether SB3 would transpose this observation space to channels-first (``VecTransposeImage``)."""
    return isinstance(space, spaces.Box) and is_image_space(space) and not is_image_space_channels_first(space)


def agent_input_space(
    env_space: spaces.Space, n_other_agents: int, comm_dim: int, window: int, n_masked_actions: int | None = None
) -> spaces.Dict:
    """
    What one agent sees: its own observation and, with a channel, its inbox (optionally windowed), plus its
    action mask (``n_masked_actions`` entries, never windowed: only the latest applies) when its env reports one.

    Channels-last images are transposed to channels-first, as SB3's ``VecTransposeImage`` does.
    """
    if isinstance(env_space, spaces.Dict):
        raise ValueError(f"Dict env observations are not supported yet (got {env_space}); flatten them with a wrapper")
    if isinstance(env_space, spaces.Box) and channels_last_image(env_space):
        env_space = VecTransposeImage.transpose_space(env_space)
    inputs: dict[str, spaces.Space] = {OBS_KEY: env_space}
    if comm_dim > 0:
        inputs[INBOX_KEY] = spaces.Box(-1.0, 1.0, (n_other_agents * comm_dim,), dtype=np.float32)
    if window > 1:
        inputs = {key: windowed_space(space, window) for key, space in inputs.items()}
    if n_masked_actions is not None:
        inputs[ACTION_MASK_KEY] = spaces.Box(0.0, 1.0, (n_masked_actions,), dtype=np.float32)
    return spaces.Dict(inputs)


def resolve_policy_class(policy: str | type[CommActorCriticPolicy]) -> type[CommActorCriticPolicy]:
    if isinstance(policy, str):
        if policy not in CommA2C.policy_aliases:
            raise ValueError(f"unknown policy {policy!r}; allowed: {sorted(CommA2C.policy_aliases)}")
        return CommA2C.policy_aliases[policy]  # type: ignore[return-value]
    if not (isinstance(policy, type) and issubclass(policy, CommActorCriticPolicy)):
        raise ValueError(
            f"policy must be one of {sorted(CommA2C.policy_aliases)} or a CommActorCriticPolicy subclass, got {policy!r}"
        )
    return policy


def check_parallel_env(env: ParallelEnv) -> list[str]:
    """The ``possible_agents`` of a PettingZoo ``ParallelEnv`` (a clear error for anything else)."""
    if not (hasattr(env, "possible_agents") and hasattr(env, "observation_space") and hasattr(env, "action_space")):
        raise ValueError(f"env_fn must build a PettingZoo ParallelEnv, got {type(env).__name__}")
    possible_agents = list(env.possible_agents)
    if len(set(possible_agents)) != len(possible_agents) or not possible_agents:
        raise ValueError(f"possible_agents must be a non-empty list of unique ids, got {possible_agents}")
    return possible_agents


def masked_action_counts(env: ParallelEnv, possible_agents: list[str], seed: int | None) -> dict[str, int]:
    """``{agent: n_actions}`` of the agents whose first reset (with ``seed``) reports ``infos[agent]["action_mask"]``."""
    _, infos = env.reset(seed=seed)
    masked = {}
    for agent_id in possible_agents:
        if "action_mask" in (infos.get(agent_id) or {}):
            action_space = env.action_space(agent_id)
            if not isinstance(action_space, spaces.Discrete):
                raise ValueError(
                    f"agent {agent_id!r} reports an action_mask but its action space is {action_space}, not Discrete"
                )
            masked[agent_id] = int(action_space.n)
    return masked
