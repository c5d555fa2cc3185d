"""
Hyperparameters: load ``hyperparams/<algo>.yml``, validate every key and value, and turn an entry into FDMARL arguments.

A YAML file is keyed by env id, with a ``default`` entry used for ids it does not list (rl-zoo semantics: the
env's entry replaces ``default``, it is not merged). Values are kept raw (``"lin_7e-4"``, ``!!float 1e6``) until
:func:`team_arguments` converts them, so that configs can be written back as YAML.
"""

import difflib
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import yaml
from stable_baselines3.common.torch_layers import CombinedExtractor
from torch import nn

from sb3_fdmarl.action_influence import COUNTERFACTUAL_MESSAGES, INFLUENCE_TARGETS
from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
from sb3_fdmarl.learning_aids import LISTENING_COUNTERFACTUALS
from sb3_fdmarl.message_privacy import DECODER_INPUTS
from sb3_fdmarl.team import ENGINES
from sb3_fdmarl.team.ray_engine import RAY_OPTIONS
from sb3_fdmarl.torch_layers import SmallCnnExtractor
from sb3_fdmarl.window_lstm import WindowedLstmExtractor
from zoo.algos import ALGO_CATALOGUE, ALGOS, check_method
from zoo.utils import ZooError, linear_schedule

HYPERPARAMS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "hyperparams")
DEFAULT_ENTRY = "default"
POLICIES = ("MlpCommPolicy", "LstmCommPolicy")
ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
FEATURES_EXTRACTORS: dict[str, type[nn.Module]] = {
    "CombinedExtractor": CombinedExtractor,
    "SmallCnnExtractor": SmallCnnExtractor,
    "WindowedLstmExtractor": WindowedLstmExtractor,
}

Check = Callable[[Any], str | None]  # returns what the value must be, or None when it is valid


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _integer(minimum: int) -> Check:
    def check(value: Any) -> str | None:
        valid = isinstance(value, int) and not isinstance(value, bool) and value >= minimum
        return None if valid else f"an integer >= {minimum}"

    return check


def _bounds(low: float | None, high: float | None, low_open: bool) -> str:
    parts = ([f"{'>' if low_open else '>='} {low}"] if low is not None else []) + ([f"<= {high}"] if high is not None else [])
    return " ".join(["a number", " and ".join(parts)]).strip()


def _in_bounds(value: Any, low: float | None, high: float | None, low_open: bool) -> bool:
    if not _number(value):
        return False
    above = low is None or value > low or (value == low and not low_open)
    return above and (high is None or value <= high)


def _float(low: float | None = None, high: float | None = None, low_open: bool = False) -> Check:
    def check(value: Any) -> str | None:
        return None if _in_bounds(value, low, high, low_open) else _bounds(low, high, low_open)

    return check


def _float_or_null(low: float, low_open: bool) -> Check:
    def check(value: Any) -> str | None:
        return None if value is None or _in_bounds(value, low, None, low_open) else f"{_bounds(low, None, low_open)} or null"

    return check


def _float_or_schedule(low: float, low_open: bool) -> Check:
    expected = f"{_bounds(low, None, low_open)} or a schedule 'lin_<number>'"

    def check(value: Any) -> str | None:
        if isinstance(value, str) and value.startswith("lin_"):
            try:
                value = float(value[len("lin_") :])
            except ValueError:
                return expected
        return None if _in_bounds(value, low, None, low_open) else expected

    return check


def _choice(choices: tuple[str, ...]) -> Check:
    return lambda value: None if value in choices else f"one of {', '.join(choices)}"


def _boolean(value: Any) -> str | None:
    return None if isinstance(value, bool) else "true or false"


def _mapping(value: Any) -> str | None:
    return None if isinstance(value, dict) and all(isinstance(key, str) for key in value) else "a mapping of names to values"


def _pair(value: Any, valid: Callable[[Any], bool]) -> bool:
    return isinstance(value, (list, tuple)) and len(value) == 2 and all(map(valid, value)) and value[0] <= value[1]


def _ray_options(value: Any) -> str | None:
    allowed = f"a mapping with keys among {', '.join(RAY_OPTIONS)} (engine: ray)"
    return None if _mapping(value) is None and set(value) <= set(RAY_OPTIONS) else allowed


CURRICULUM_KEYS = ("fraction", "timesteps", "p_arrive")


def _arrival_curriculum(value: Any) -> str | None:
    expected = (
        "null or a mapping with fraction: [f0, f1] (0 <= f0 <= f1 <= 1) or timesteps: [s0, s1] (integers, "
        "0 <= s0 <= s1), and optionally p_arrive: [start, end] (0 <= start <= end <= 1)"
    )
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) - set(CURRICULUM_KEYS) or ("fraction" in value) == ("timesteps" in value):
        return expected
    unit = lambda x: _number(x) and 0 <= x <= 1  # noqa: E731
    count = lambda x: isinstance(x, int) and not isinstance(x, bool) and x >= 0  # noqa: E731
    checks = {"fraction": unit, "timesteps": count, "p_arrive": unit}
    return None if all(_pair(value[key], checks[key]) for key in value) else expected


def _timesteps(value: Any) -> str | None:
    return None if _number(value) and value >= 1 and float(value).is_integer() else "a whole number >= 1 (e.g. !!float 1e6)"


TEAM_KEYS: dict[str, Check] = {
    "n_timesteps": _timesteps,
    "policy": _choice(POLICIES),
    "n_envs": _integer(1),
    "policy_kwargs": _mapping,
    "env_kwargs": _mapping,
    "arrival_curriculum": _arrival_curriculum,
    "engine": _choice(ENGINES),
    "engine_options": _ray_options,
}
CHANNEL_KEYS: dict[str, Check] = {"comm_dim": _integer(1)}
INFLUENCE_KEYS: dict[str, Check] = {
    "influence_coef": _float_or_schedule(0.0, low_open=True),
    "influence_target": _choice(INFLUENCE_TARGETS),
    "counterfactual_messages": _choice(COUNTERFACTUAL_MESSAGES),
}
AGENT_KEYS: dict[str, Check] = {
    "n_steps": _integer(1),
    "learning_rate": _float_or_schedule(0.0, low_open=True),
    "gamma": _float(0.0, 1.0),
    "gae_lambda": _float(0.0, 1.0),
    "ent_coef": _float(0.0),
    "vf_coef": _float(0.0),
    "max_grad_norm": _float(0.0, low_open=True),
    "use_rms_prop": _boolean,
    "rms_prop_eps": _float(0.0, low_open=True),
    "normalize_advantage": _boolean,
}
COMM_AGENT_KEYS: dict[str, Check] = {
    "r_env_weight": _float(),
    "comm_coef": _float(0.0),
    "comm_ent_coef": _float(0.0),
    "comm_vf_coef": _float(0.0),
    "n_counterfactuals": _integer(1),
    "n_kl_samples": _integer(1),
    "influence_clip": _float(0.0, low_open=True),
    "kl_estimator": _choice(("mc", "moment")),
    "moc_gradient_steps": _integer(1),
    "positive_signalling_coef": _float(0.0),
    "positive_listening_coef": _float(0.0),
    "listening_counterfactual": _choice(LISTENING_COUNTERFACTUALS),
    "message_dropout": _float(0.0, 1.0),
    "influence_warmup": _float(0.0, 1.0),
    "comm_std_final": _float(0.0, low_open=True),
    "message_autoencoder_coef": _float(0.0),
    "influence_log_interval": _integer(0),
    "message_noise_multiplier": _float(0.0),
    "message_clip": _float_or_null(0.0, low_open=True),
    "message_delta": _float(0.0, 1.0, low_open=True),
    "message_decoder_input": _choice(DECODER_INPUTS),
}


def allowed_keys(algo: str) -> dict[str, Check]:
    """
    Keys a hyperparameter entry of ``algo`` may hold, with their checks.

    ``ia2c`` has no channel (no ``comm_dim`` and no comm keys); ``fdmarl_noinf`` and ``fdmarl_grounded`` have a
    channel but no ``influence_coef`` (it is 0 by definition) and no ``influence_target``.
    """
    if algo not in ALGOS:
        raise ZooError(f"unknown algo {algo!r}; allowed: {', '.join(ALGOS)}")
    keys = {**TEAM_KEYS, **AGENT_KEYS}
    if ALGO_CATALOGUE[algo].channel:
        keys.update({**CHANNEL_KEYS, **COMM_AGENT_KEYS})
    if ALGO_CATALOGUE[algo].influence:
        keys.update(INFLUENCE_KEYS)
    return keys


def validate(hyperparams: dict[str, Any], algo: str, source: str) -> None:
    """
    Check every key and value of one entry.

    :param hyperparams: The entry (raw YAML values).
    :param algo: One of :data:`ALGOS`.
    :param source: Where the entry comes from, for the error message (``"hyperparams/fdmarl.yml [grid_meet-8x8]"``).
    :raises ZooError: On an unknown key (naming the allowed ones) or a bad value.
    """
    allowed = allowed_keys(algo)
    for key, value in hyperparams.items():
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ZooError(f"{source}: unknown key {key!r} for {algo}{hint}; allowed: {', '.join(sorted(allowed))}")
        expected = allowed[key](value)
        if expected is not None:
            raise ZooError(f"{source}: {key} must be {expected}, got {value!r}")


def hyperparams_file(algo: str) -> str:
    """Path of the default YAML file of ``algo``."""
    return os.path.join(HYPERPARAMS_DIR, f"{algo}.yml")


def load_hyperparams(
    algo: str, env_id: str, conf_file: str | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """
    The validated hyperparameters of ``algo`` on ``env_id``: the env's YAML entry (or ``default``) plus ``overrides``.

    :param algo: One of :data:`ALGOS`.
    :param env_id: Env id, the key looked up in the YAML file.
    :param conf_file: YAML file to read instead of ``hyperparams/<algo>.yml``.
    :param overrides: ``-params`` values; they replace the entry's (a ``policy_kwargs`` or ``env_kwargs`` override
        is merged key by key).
    :return: Raw values, sorted by key.
    """
    path = conf_file or hyperparams_file(algo)
    try:
        with open(path) as file:
            content = yaml.safe_load(file)
    except OSError as error:
        raise ZooError(f"cannot read hyperparameters file {path}: {error.strerror}") from None
    except yaml.YAMLError as error:
        raise ZooError(f"{path} is not valid YAML: {str(error).splitlines()[0]}") from None
    if not isinstance(content, dict):
        raise ZooError(f"{path} must map env ids to hyperparameter entries")
    key = env_id if env_id in content else DEFAULT_ENTRY
    if key not in content:
        raise ZooError(f"{path} has no entry for {env_id!r} and no {DEFAULT_ENTRY!r} entry")
    entry = content[key] or {}
    if not isinstance(entry, dict):
        raise ZooError(f"{path} [{key}] must be a mapping of hyperparameters, got {entry!r}")
    validate(entry, algo, f"{os.path.relpath(path)} [{key}]")
    hyperparams = dict(entry)
    if overrides:
        validate(overrides, algo, "-params")
        for name, value in overrides.items():
            if name in ("policy_kwargs", "env_kwargs"):
                hyperparams[name] = {**hyperparams.get(name, {}), **value}
            else:
                hyperparams[name] = value
    return dict(sorted(hyperparams.items()))


def to_value(value: Any) -> Any:
    """A raw number or ``lin_<x>`` string as a float or an SB3 schedule."""
    if isinstance(value, str) and value.startswith("lin_"):
        return linear_schedule(float(value[len("lin_") :]))
    return float(value)


def policy_kwargs_value(policy_kwargs: dict[str, Any]) -> dict[str, Any]:
    """
    ``policy_kwargs`` with ``activation_fn`` (``tanh``, ``relu``, ``elu``, ``leaky_relu``) and
    ``features_extractor_class`` (``CombinedExtractor``, ``SmallCnnExtractor``, ``WindowedLstmExtractor``) given by name.
    """
    converted = dict(policy_kwargs)
    for key, choices in (("activation_fn", ACTIVATIONS), ("features_extractor_class", FEATURES_EXTRACTORS)):
        if isinstance(converted.get(key), str):
            name = converted[key]
            if name not in choices:
                raise ZooError(f"policy_kwargs: {key} must be one of {', '.join(choices)}, got {name!r}")
            converted[key] = choices[name]
    return converted


@dataclass
class TeamArguments:
    """
    An entry turned into what building and training a team needs.

    ``curriculum_timesteps`` is the span ``(s0, s1)`` of team timesteps over which the arrival rate rises (``None``:
    no curriculum); a ``fraction`` entry is resolved against ``n_timesteps``, so a resumed run keeps its span.
    """

    n_timesteps: int
    env_kwargs: dict[str, Any]
    team_kwargs: dict[str, Any]
    curriculum_timesteps: tuple[int, int] | None = None

    def curriculum_callback(self) -> ArrivalCurriculumCallback | None:
        """The team callback that drives the arrival curriculum, or ``None``."""
        if self.curriculum_timesteps is None:
            return None
        return ArrivalCurriculumCallback(curriculum_timesteps=self.curriculum_timesteps)


def curriculum_arguments(hyperparams: dict[str, Any], n_timesteps: int) -> tuple[dict[str, Any], tuple[int, int] | None]:
    """
    The env kwargs and the curriculum span of an entry's ``arrival_curriculum``.

    ``arrival_curriculum`` (Traffic Junction) drives
    :class:`~sb3_fdmarl.curriculum.ArrivalCurriculumCallback`: the training envs' arrival rate rises from
    ``p_arrive[0]`` to ``p_arrive[1]`` (the env's ``p_arrive`` kwarg; without it, the level's own rates) over
    ``fraction`` of ``n_timesteps`` or over the absolute ``timesteps`` span, and evaluation runs at the final rate.

    :return: ``(env_kwargs, (s0, s1) or None)``
    """
    env_kwargs = dict(hyperparams.get("env_kwargs", {}))
    curriculum = hyperparams.get("arrival_curriculum")
    if curriculum is None:
        return env_kwargs, None
    if "p_arrive" in curriculum:
        if "p_arrive" in env_kwargs:
            raise ZooError(
                f"arrival_curriculum sets p_arrive {curriculum['p_arrive']!r} and env_kwargs sets p_arrive "
                f"{env_kwargs['p_arrive']!r}: set it in one place (e.g. -params 'arrival_curriculum:{{...}}')"
            )
        env_kwargs["p_arrive"] = list(curriculum["p_arrive"])
    if "timesteps" in curriculum:
        return env_kwargs, (int(curriculum["timesteps"][0]), int(curriculum["timesteps"][1]))
    f0, f1 = curriculum["fraction"]
    return env_kwargs, (round(f0 * n_timesteps), round(f1 * n_timesteps))


def team_arguments(hyperparams: dict[str, Any], algo: str, check: bool = True) -> TeamArguments:
    """
    Convert a validated entry into ``FDMARL`` keyword arguments (``agent_kwargs`` gathered), the budget and the env kwargs.

    Algos without an influence get ``influence_coef=0`` and ``ia2c`` gets ``comm_dim=0``; settings that train another
    algo's method than ``algo`` are an error (:func:`zoo.algos.check_method`) unless ``check`` is False (a run folder's
    saved config, resumed as it was written).
    """
    if "n_timesteps" not in hyperparams:
        raise ZooError(f"no n_timesteps for {algo}: set it in the YAML entry or pass -n")
    agent_kwargs = {}
    for key in (*AGENT_KEYS, *COMM_AGENT_KEYS, *(key for key in INFLUENCE_KEYS if key != "influence_coef")):
        if key in hyperparams:
            value = hyperparams[key]
            agent_kwargs[key] = to_value(value) if key == "learning_rate" else value
    comm_dim = hyperparams.get("comm_dim", 8) if ALGO_CATALOGUE[algo].channel else 0
    influence_coef = to_value(hyperparams.get("influence_coef", 0.1)) if ALGO_CATALOGUE[algo].influence else 0.0
    if check:
        check_method(algo, comm_dim, influence_coef, agent_kwargs, f"{algo} settings")
    team_kwargs = {
        "policy": hyperparams.get("policy", POLICIES[0]),
        "n_envs": hyperparams.get("n_envs", 1),
        "comm_dim": comm_dim,
        "influence_coef": influence_coef,
        "policy_kwargs": policy_kwargs_value(hyperparams.get("policy_kwargs", {})),
        "agent_kwargs": agent_kwargs,
        "engine": hyperparams.get("engine", ENGINES[0]),
        "engine_options": hyperparams.get("engine_options"),
    }
    n_timesteps = int(hyperparams["n_timesteps"])
    env_kwargs, curriculum_timesteps = curriculum_arguments(hyperparams, n_timesteps)
    return TeamArguments(n_timesteps, env_kwargs, team_kwargs, curriculum_timesteps)
