"""Checks of :class:`~sb3_fdmarl.comm_a2c.CommA2C`'s channel and learning-aid options: one clear error per bad value."""

import numpy as np

from sb3_fdmarl.action_influence import COUNTERFACTUAL_MESSAGES, INFLUENCE_TARGETS
from sb3_fdmarl.argument_checks import is_integer
from sb3_fdmarl.influence import KL_ESTIMATORS
from sb3_fdmarl.learning_aids import LISTENING_COUNTERFACTUALS


def check_comm_options(
    kl_estimator: str,
    n_counterfactuals: int,
    n_kl_samples: int,
    moc_gradient_steps: int,
    influence_clip: float,
    positive_signalling_coef: float,
    positive_listening_coef: float,
    listening_counterfactual: str,
    message_dropout: float,
    influence_warmup: float,
    message_autoencoder_coef: float,
    comm_std_final: float | None,
    learn_comm_std: object,
    influence_target: str = "message",
    influence_log_interval: int = 0,
    counterfactual_messages: str = "policy",
) -> None:
    """
    Raise a ``ValueError`` naming the first bad option and what is allowed (the parameters are
    :class:`~sb3_fdmarl.comm_a2c.CommA2C`'s, ``learn_comm_std`` its policy's).
    """
    if influence_target not in INFLUENCE_TARGETS:
        raise ValueError(f"unknown influence_target {influence_target!r}; allowed: {INFLUENCE_TARGETS}")
    if counterfactual_messages not in COUNTERFACTUAL_MESSAGES:
        raise ValueError(f"unknown counterfactual_messages {counterfactual_messages!r}; allowed: {COUNTERFACTUAL_MESSAGES}")
    if not is_integer(influence_log_interval) or influence_log_interval < 0:
        raise ValueError(f"influence_log_interval must be an integer >= 0, got {influence_log_interval!r}")
    if kl_estimator not in KL_ESTIMATORS:
        raise ValueError(f"unknown kl_estimator {kl_estimator!r}; allowed: {KL_ESTIMATORS}")
    for name, value, minimum in (
        ("n_counterfactuals", n_counterfactuals, 1),
        ("n_kl_samples", n_kl_samples, 1),
        ("moc_gradient_steps", moc_gradient_steps, 0),
    ):
        if not is_integer(value) or value < minimum:
            raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if listening_counterfactual not in LISTENING_COUNTERFACTUALS:
        raise ValueError(
            f"unknown listening_counterfactual {listening_counterfactual!r}; allowed: {LISTENING_COUNTERFACTUALS}"
        )
    if not influence_clip > 0:
        raise ValueError(f"influence_clip must be > 0, got {influence_clip!r}")
    for option, number, upper in (
        ("positive_signalling_coef", positive_signalling_coef, np.inf),
        ("positive_listening_coef", positive_listening_coef, np.inf),
        ("message_dropout", message_dropout, 1.0),
        ("influence_warmup", influence_warmup, 1.0),
        ("message_autoencoder_coef", message_autoencoder_coef, np.inf),
    ):
        if isinstance(number, bool) or not isinstance(number, (int, float, np.floating)) or not 0 <= number < upper:
            raise ValueError(f"{option} must be a number in [0, {upper}), got {number!r}")
    if comm_std_final is not None:
        if (
            isinstance(comm_std_final, bool)
            or not isinstance(comm_std_final, (int, float, np.floating))
            or not 0 < comm_std_final < np.inf
        ):
            raise ValueError(f"comm_std_final must be a number > 0 or None, got {comm_std_final!r}")
        if learn_comm_std:
            raise ValueError(
                f"comm_std_final={comm_std_final} anneals the message std, which a trained std would fight: "
                "set policy_kwargs['learn_comm_std'] = False"
            )


def check_layer_widths(name: str, widths: object, allow_dict: bool = False) -> None:
    """
    Raise a ``ValueError`` unless ``widths`` is a list of hidden-layer widths, each an integer >= 1 (``[]``: no
    hidden layer); with ``allow_dict``, also SB3's ``dict(pi=[...], vf=[...])``.

    :param name: the option's name in the message
    :param widths: the option's value
    :param allow_dict: accept SB3's separate actor and critic layers (``net_arch``)
    """
    if allow_dict and isinstance(widths, dict):
        unknown = sorted(set(widths) - {"pi", "vf"})
        if unknown:
            raise ValueError(f"{name} keys must be 'pi' and 'vf', got {unknown}")
        for key, value in widths.items():
            check_layer_widths(f"{name}[{key!r}]", value)
        return
    if not isinstance(widths, (list, tuple)) or any(not is_integer(width) or width < 1 for width in widths):
        allowed = "a list of layer widths, integers >= 1" + (" (or dict(pi=[...], vf=[...]))" if allow_dict else "")
        raise ValueError(f"{name} must be {allowed}, got {widths!r}")
