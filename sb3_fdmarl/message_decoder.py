"""What an agent's message decoder (the message autoencoder) reconstructs: its own observation of the step it sends in."""

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, preprocess_obs

MESSAGE_DECODER_TARGETS = ("observation", "observation_and_action")


def check_decoder_observation_space(space: spaces.Space) -> None:
    """Raise a ``ValueError`` unless a decoder can reconstruct an observation of ``space`` (a Box or a Discrete)."""
    if isinstance(space, (spaces.Dict, spaces.Tuple)):
        raise ValueError(f"a message decoder (message autoencoder) needs a Box or Discrete env observation, got {space}")


def own_frame_dim(space: spaces.Space, window: int) -> int:
    """
    Width of one step of the agent's own observation.

    :param space: the policy's space of the agent's own observation (``Box(window, ...)`` for a windowed policy)
    :param window: number of past inputs the policy sees (1: the space is the env's own)
    :return: the flattened width of one step
    """
    if window == 1:
        return get_flattened_obs_dim(space)
    assert space.shape is not None
    return int(np.prod(space.shape[1:]))


def newest_own_frame(own_observation: th.Tensor, space: spaces.Space, window: int) -> th.Tensor:
    """
    The agent's own observation of the step it acts and sends in, flattened: the last step of a window (oldest
    first), scaled as :class:`~sb3_fdmarl.window_lstm.WindowedLstmExtractor` scales its inputs.

    :param own_observation: ``(batch, ...)`` inputs under the policy's ``"obs"`` key
    :param space: the policy's space of those inputs
    :param window: number of past inputs the policy sees
    :return: ``(batch, own_frame_dim(space, window))``
    """
    if window == 1:
        preprocessed = preprocess_obs(own_observation, space)
        assert isinstance(preprocessed, th.Tensor)
        return preprocessed.float().flatten(1)
    scale = 1.0 / 255.0 if space.dtype == np.uint8 else 1.0
    return own_observation[:, -1].float().flatten(1) * scale
