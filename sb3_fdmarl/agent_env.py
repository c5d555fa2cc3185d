"""A VecEnv that only exposes one agent's spaces, so each agent is an ordinary SB3 algorithm."""

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn


def zeros_like_space(space: spaces.Space, batch: int) -> Any:
    """A batch of zero observations of ``space`` (a dict of arrays for Dict spaces)."""
    if isinstance(space, spaces.Dict):
        return {key: zeros_like_space(subspace, batch) for key, subspace in space.spaces.items()}
    return np.zeros((batch, *space.shape), dtype=space.dtype)  # type: ignore[misc]


class AgentSpaceVecEnv(VecEnv):
    """
    Spaces of one agent, ``n_envs`` wide. The team trainer drives the real environments: ``reset`` returns
    zeros (SB3's ``_setup_learn`` calls it) and ``step`` raises.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, num_envs: int):
        super().__init__(num_envs, observation_space, action_space)

    def reset(self) -> VecEnvObs:
        return zeros_like_space(self.observation_space, self.num_envs)

    def step_async(self, actions: np.ndarray) -> None:
        raise RuntimeError("an FD-MARL agent does not step its own env: the FDMARL team trainer steps the shared envs")

    def step_wait(self) -> VecEnvStepReturn:
        raise RuntimeError("an FD-MARL agent does not step its own env: the FDMARL team trainer steps the shared envs")

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [None for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        pass

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        raise RuntimeError(f"AgentSpaceVecEnv has no underlying env to call {method_name!r} on")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: Any) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)
