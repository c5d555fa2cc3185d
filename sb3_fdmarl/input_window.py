"""Sliding windows of past agent inputs for windowed-LSTM trunks."""

import numpy as np
from gymnasium import spaces

from sb3_fdmarl.agent_inputs import ACTION_MASK_KEY


def windowed_space(space: spaces.Space, window: int) -> spaces.Box:
    """``Box`` with a leading window axis (oldest input first)."""
    if not isinstance(space, spaces.Box):
        raise ValueError(f"a window of past inputs needs Box observations, got {space}; flatten or one-hot it first")
    low = np.broadcast_to(space.low, space.shape)
    high = np.broadcast_to(space.high, space.shape)
    return spaces.Box(np.stack([low] * window), np.stack([high] * window), dtype=space.dtype)  # type: ignore[arg-type]


class InputWindow:
    """
    The last ``window`` inputs of one agent in each env copy; a new life of the agent empties its window.
    The action mask is not windowed: only the latest one says what the agent may do now, so it passes through.

    :param input_space: ``Dict`` space of one input
    :param window: number of inputs kept
    :param n_envs: number of env copies
    """

    def __init__(self, input_space: spaces.Dict, window: int, n_envs: int):
        self.n_envs = n_envs
        self.history = {
            key: np.zeros((n_envs, window, *space.shape), dtype=space.dtype)  # type: ignore[misc]
            for key, space in input_space.spaces.items()
            if key != ACTION_MASK_KEY
        }

    def push(self, inputs: dict[str, np.ndarray], new_life: np.ndarray) -> dict[str, np.ndarray]:
        """Append the newest inputs (after emptying the windows where ``new_life``) and return the windows."""
        self.clear(new_life.astype(bool))
        for key, history in self.history.items():
            history[:, :-1] = history[:, 1:]
            history[:, -1] = inputs[key]
        return self._with_mask({key: history.copy() for key, history in self.history.items()}, inputs)

    def clear(self, envs: np.ndarray) -> None:
        """Empty the windows of the env copies where ``envs`` (bool, ``(n_envs,)``) is True."""
        for history in self.history.values():
            history[envs] = 0

    def peek(self, inputs: dict[str, np.ndarray], new_life: np.ndarray) -> dict[str, np.ndarray]:
        """The windows that ``push(inputs, new_life)`` would give, without changing the state."""
        peeked = {}
        for key, history in self.history.items():
            older = history[:, 1:].copy()
            older[new_life.astype(bool)] = 0
            peeked[key] = np.concatenate([older, inputs[key][:, None]], axis=1)
        return self._with_mask(peeked, inputs)

    @staticmethod
    def _with_mask(windows: dict[str, np.ndarray], inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if ACTION_MASK_KEY in inputs:
            windows[ACTION_MASK_KEY] = inputs[ACTION_MASK_KEY]
        return windows
