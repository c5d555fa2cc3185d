"""Feature extractors for the image-based environments (e.g. Cleanup)."""

from __future__ import annotations

import gymnasium
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space_channels_first
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class SmallCnnExtractor(BaseFeaturesExtractor):
    """The small network of the sequential-social-dilemma baselines: one 3x3 conv, then two dense layers.

    Accepts either an image ``Box`` or a ``Dict`` space whose ``image_key`` entry is the image; every other
    entry of the ``Dict`` (e.g. ``"inbox"``, the received messages) is flattened and concatenated to the conv
    features before the dense layers. Images may be channels-last (HWC, as the envs return them) or
    channels-first (CHW, after SB3's ``VecTransposeImage``); they are transposed to CHW inside ``forward``.
    ``uint8`` inputs are scaled by 1/255; float inputs are taken as already scaled, which is what SB3's
    ``preprocess_obs`` hands over for image spaces when ``normalize_images=True``.

    :param observation_space: image ``Box`` or ``Dict`` space holding one.
    :param n_filters: number of conv filters.
    :param kernel_size: conv kernel size (stride 1, no padding).
    :param hidden_sizes: widths of the dense layers; the last one is ``features_dim``.
    :param image_key: key of the image in a ``Dict`` space.
    """

    def __init__(
        self,
        observation_space: gymnasium.Space,
        n_filters: int = 6,
        kernel_size: int = 3,
        hidden_sizes: tuple[int, ...] = (32, 32),
        image_key: str = "obs",
    ) -> None:
        if isinstance(observation_space, spaces.Dict):
            if image_key not in observation_space.spaces:
                raise ValueError(f"Dict observation space has no image key {image_key!r}: keys are {list(observation_space)}.")
            image_space = observation_space[image_key]
            extra_keys = [key for key in observation_space.spaces if key != image_key]
            extra_dim = sum(spaces.flatdim(observation_space[key]) for key in extra_keys)
        else:
            image_space, extra_keys, extra_dim = observation_space, [], 0
        if not isinstance(image_space, spaces.Box) or len(image_space.shape) != 3:
            raise ValueError(f"SmallCnnExtractor needs a 3-d image Box, got {image_space}.")
        if not hidden_sizes:
            raise ValueError("hidden_sizes must name at least one dense layer.")
        super().__init__(observation_space, features_dim=hidden_sizes[-1])
        self.image_key = image_key
        self.extra_keys = extra_keys
        self.channels_first = is_image_space_channels_first(image_space)
        n_channels = image_space.shape[0] if self.channels_first else image_space.shape[-1]
        self.cnn = nn.Sequential(nn.Conv2d(n_channels, n_filters, kernel_size), nn.ReLU(), nn.Flatten())
        with th.no_grad():
            sample = th.as_tensor(image_space.sample()[None]).float()
            n_conv = self.cnn(self._to_chw(sample)).shape[1]
        layers: list[nn.Module] = []
        in_dim = n_conv + extra_dim
        for width in hidden_sizes:
            layers += [nn.Linear(in_dim, width), nn.ReLU()]
            in_dim = width
        self.mlp = nn.Sequential(*layers)

    def _to_chw(self, image: th.Tensor) -> th.Tensor:
        return image if self.channels_first else image.permute(0, 3, 1, 2)

    def forward(self, observations: th.Tensor | dict[str, th.Tensor]) -> th.Tensor:
        if isinstance(observations, dict):
            image = observations[self.image_key]
            extras = [th.flatten(observations[key].float(), start_dim=1) for key in self.extra_keys]
        else:
            image, extras = observations, []
        if image.dtype == th.uint8:
            image = image.float() / 255.0
        return self.mlp(th.cat([self.cnn(self._to_chw(image.float())), *extras], dim=1))
