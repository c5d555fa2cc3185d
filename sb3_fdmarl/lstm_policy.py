"""The communicating actor-critic with a windowed-LSTM trunk (the paper's recurrent agents)."""

from typing import Any

from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from sb3_fdmarl.policies import CommActorCriticPolicy
from sb3_fdmarl.window_lstm import WindowedLstmExtractor


class LstmCommPolicy(CommActorCriticPolicy):
    """
    ``CommActorCriticPolicy`` with a windowed-LSTM trunk: an LSTM runs over the last ``window`` inputs
    (paper Sec. V-D: "LSTM with fixed sequence length 4"), so no hidden state is stored in the buffer.
    The team trainer stacks the window; see :class:`sb3_fdmarl.window_lstm.WindowedLstmExtractor`.

    The actor and the critic have an LSTM each by default (``share_features_extractor=False``, as sb3-contrib's
    ``RecurrentPPO`` defaults to ``shared_lstm=False`` with a critic LSTM): with one shared LSTM the value losses of both
    heads drive its features and, measured on grid_meet_v1 8x8 (seed 0), the action distribution collapsed onto "stay"
    within 10k env steps (0 / 6 / 16 / 18 % success at 50k / 100k / 150k / 200k against 38 / 50 / 50 / 54 % with two).
    """

    default_window = 4

    def __init__(
        self,
        *args: Any,
        features_extractor_class: type[BaseFeaturesExtractor] = WindowedLstmExtractor,
        share_features_extractor: bool = False,
        **kwargs: Any,
    ):
        window = kwargs.get("window")
        if window is not None and window < 2:
            raise ValueError(f"LstmCommPolicy needs a window of at least 2 inputs, got window={window}; use MlpCommPolicy")
        super().__init__(  # type: ignore[misc]
            *args,
            features_extractor_class=features_extractor_class,
            share_features_extractor=share_features_extractor,
            **kwargs,
        )
