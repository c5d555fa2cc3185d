"""Windowed-LSTM features extractor: an LSTM over the last ``window`` agent inputs, no stored hidden state."""

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class WindowedLstmExtractor(BaseFeaturesExtractor):
    """
    Run an LSTM over a window of past inputs and return its last output.

    Every key of the Dict observation space is a Box whose first axis is the window (oldest first); each
    key is flattened per time step (uint8 keys scaled to [0, 1]) and the keys are concatenated.

    :param observation_space: ``Dict`` of ``Box(window, ...)`` spaces
    :param hidden_size: LSTM hidden size (the features dimension)
    """

    def __init__(self, observation_space: spaces.Dict, hidden_size: int = 64):
        super().__init__(observation_space, features_dim=hidden_size)
        windows = {key: space.shape[0] for key, space in observation_space.spaces.items() if isinstance(space, spaces.Box)}
        if len(windows) != len(observation_space.spaces) or len(set(windows.values())) != 1:
            raise ValueError(
                f"WindowedLstmExtractor needs Box spaces sharing one leading window axis, got {observation_space}"
            )
        self.window = next(iter(windows.values()))
        # uint8 inputs (windowed images are no longer SB3 image spaces, so SB3 does not scale them) are scaled here.
        self.scales = {key: 1.0 / 255.0 if space.dtype == np.uint8 else 1.0 for key, space in observation_space.spaces.items()}
        input_size = sum(int(np.prod(space.shape[1:])) for space in observation_space.spaces.values())  # type: ignore[index, misc]
        self.lstm = nn.LSTM(input_size, hidden_size, batch_first=True)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        steps = [  # only the keys it was built on: an agent's action mask is not a feature
            observations[key].float().reshape(observations[key].shape[0], self.window, -1) * scale
            for key, scale in self.scales.items()
        ]
        output, _ = self.lstm(th.cat(steps, dim=-1))
        return output[:, -1]
