"""
Loading agent files without unpickling anything.

An SB3 zip stores every attribute that JSON cannot hold (the policy class, spaces, schedules, ``policy_kwargs``
with classes in it) as a base64 cloudpickle entry marked ``:serialized:`` in its ``data`` JSON, and
``BaseAlgorithm.load`` unpickles them: loading a file from someone else can run their code. Tensors are already
read with ``torch.load(weights_only=True)``. So :meth:`sb3_fdmarl.CommA2C.save` also writes ``safe_settings``, a
plain-JSON description of those attributes (classes by name from an allowlist, spaces and schedules by their
fields), and an untrusted load hands SB3 every ``:serialized:`` entry through its ``custom_objects`` hook, rebuilt
from ``safe_settings`` or reset (training-state caches), so ``cloudpickle.loads`` is never called. An entry that
cannot be rebuilt that way is refused with an error naming it.
"""

import io
import json
import os
import pathlib
import zipfile
from collections.abc import Callable, Iterable
from typing import IO, Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.common.torch_layers import CombinedExtractor, FlattenExtractor, NatureCNN
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule
from torch import nn

from sb3_fdmarl.buffers import CommRolloutBuffer
from sb3_fdmarl.legacy_layouts import legacy_policy_kwargs, rewind, saved_with_shared_lstm
from sb3_fdmarl.torch_layers import SmallCnnExtractor
from sb3_fdmarl.window_lstm import WindowedLstmExtractor

SAFE_SETTINGS_KEY = "safe_settings"
SAFE_SETTINGS_FORMAT = "sb3_fdmarl.safe/1"
SERIALIZED = ":serialized:"
TRUST_HINT = "load a file you trust with trusted=True"

SAFE_CLASSES: dict[str, type] = {
    f"{cls.__module__}.{cls.__qualname__}": cls
    for cls in (
        nn.Tanh,
        nn.ReLU,
        nn.ELU,
        nn.LeakyReLU,
        nn.GELU,
        nn.SiLU,
        nn.Sigmoid,
        nn.Identity,
        th.optim.RMSprop,
        th.optim.Adam,
        th.optim.AdamW,
        th.optim.SGD,
        CombinedExtractor,
        FlattenExtractor,
        NatureCNN,
        SmallCnnExtractor,
        WindowedLstmExtractor,
        CommRolloutBuffer,
    )
}
"""Classes an untrusted file may name (activations, optimizers, feature extractors, the rollout buffer)."""

TRAINING_CACHES = frozenset(
    {"_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer", "lr_schedule"}
)
"""Entries an untrusted load resets to ``None``: SB3 rebuilds them (``lr_schedule`` from ``learning_rate``)."""

SAFE_DTYPES = frozenset({"float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "bool"})


class UnsafeFileError(ValueError):
    """An agent file holds an entry that only unpickling could restore."""


def _is_json(value: Any) -> bool:
    try:
        json.dumps(value, allow_nan=True)
    except (TypeError, ValueError):
        return False
    return True


def encode_value(value: Any) -> Any:
    """Plain JSON for ``value`` (allowlisted classes by name, SB3 schedules and spaces by their fields), else an
    ``{"__unsafe__": repr}`` marker that a safe load refuses."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [encode_value(item) for item in value]
    if isinstance(value, dict) and all(isinstance(key, str) for key in value):
        return {key: encode_value(item) for key, item in value.items()}
    if isinstance(value, type):
        name = f"{value.__module__}.{value.__qualname__}"
        return {"__class__": name} if SAFE_CLASSES.get(name) is value else {"__unsafe__": f"class {name}"}
    if isinstance(value, FloatSchedule):
        return {"__schedule__": "float", "value_schedule": encode_value(value.value_schedule)}
    if isinstance(value, ConstantSchedule):
        return {"__schedule__": "constant", "val": float(value.val)}
    if isinstance(value, LinearSchedule):
        return {"__schedule__": "linear", "start": value.start, "end": value.end, "end_fraction": value.end_fraction}
    if isinstance(value, spaces.Space):
        return encode_space(value)
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return {"__unsafe__": repr(value)[:120]}


def encode_space(space: spaces.Space) -> dict[str, Any]:
    """A gymnasium space as plain JSON (Box, Discrete, MultiDiscrete, MultiBinary, Dict)."""
    if isinstance(space, spaces.Box):
        return {
            "__space__": "Box",
            "low": space.low.tolist(),
            "high": space.high.tolist(),
            "shape": list(space.shape),
            "dtype": str(space.dtype),
        }
    if isinstance(space, spaces.Discrete):
        return {"__space__": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"__space__": "MultiDiscrete", "nvec": space.nvec.tolist(), "start": space.start.tolist()}
    if isinstance(space, spaces.MultiBinary):
        return {"__space__": "MultiBinary", "n": np.asarray(space.n).tolist()}
    if isinstance(space, spaces.Dict):
        return {"__space__": "Dict", "spaces": {key: encode_space(sub) for key, sub in space.spaces.items()}}
    return {"__unsafe__": repr(space)[:120]}


def decode_value(encoded: Any, where: str) -> Any:
    """Inverse of :func:`encode_value`; refuses unknown classes, schedules and markers (``where`` names the entry)."""
    if isinstance(encoded, list):
        return [decode_value(item, where) for item in encoded]
    if not isinstance(encoded, dict):
        return encoded
    if "__unsafe__" in encoded:
        raise UnsafeFileError(f"{where} is {encoded['__unsafe__']}, which only unpickling could restore; {TRUST_HINT}")
    if "__class__" in encoded:
        if encoded["__class__"] not in SAFE_CLASSES:
            raise UnsafeFileError(f"{where} names class {encoded['__class__']!r}, not in the safe list; {TRUST_HINT}")
        return SAFE_CLASSES[encoded["__class__"]]
    if "__schedule__" in encoded:
        return _decode_schedule(encoded, where)
    if "__space__" in encoded:
        return decode_space(encoded, where)
    return {key: decode_value(item, f"{where}[{key!r}]") for key, item in encoded.items()}


def _decode_schedule(encoded: dict[str, Any], where: str) -> Callable[[float], float]:
    kind = encoded["__schedule__"]
    try:
        if kind == "float":
            return FloatSchedule(decode_value(encoded["value_schedule"], where))
        if kind == "constant":
            return ConstantSchedule(float(encoded["val"]))
        if kind == "linear":
            return LinearSchedule(float(encoded["start"]), float(encoded["end"]), float(encoded["end_fraction"]))
    except (KeyError, TypeError, ValueError) as error:
        raise UnsafeFileError(f"{where}: malformed {kind!r} schedule {encoded!r}: {error}") from error
    raise UnsafeFileError(f"{where}: unknown schedule kind {kind!r}; allowed: 'float', 'constant', 'linear'")


def decode_space(encoded: dict[str, Any], where: str) -> spaces.Space:
    """Inverse of :func:`encode_space`, built with the spaces' own constructors."""
    kind = encoded.get("__space__")
    try:
        if kind == "Box":
            if encoded["dtype"] not in SAFE_DTYPES:
                raise UnsafeFileError(f"{where}: Box dtype {encoded['dtype']!r} not allowed; allowed: {sorted(SAFE_DTYPES)}")
            dtype = np.dtype(encoded["dtype"])
            low, high = np.asarray(encoded["low"], dtype=dtype), np.asarray(encoded["high"], dtype=dtype)
            return spaces.Box(low=low, high=high, shape=tuple(encoded["shape"]), dtype=dtype)  # type: ignore[arg-type]
        if kind == "Discrete":
            return spaces.Discrete(int(encoded["n"]), start=int(encoded["start"]))
        if kind == "MultiDiscrete":
            return spaces.MultiDiscrete(np.asarray(encoded["nvec"], dtype=np.int64), start=np.asarray(encoded["start"]))
        if kind == "MultiBinary":
            return spaces.MultiBinary(encoded["n"])
        if kind == "Dict":
            return spaces.Dict({key: decode_space(sub, f"{where}[{key!r}]") for key, sub in encoded["spaces"].items()})
    except UnsafeFileError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise UnsafeFileError(f"{where}: malformed {kind!r} space: {error}") from error
    raise UnsafeFileError(f"{where}: unknown space type {kind!r}; allowed: Box, Discrete, MultiDiscrete, MultiBinary, Dict")


def safe_settings(attributes: dict[str, Any], policy_aliases: dict[str, type]) -> dict[str, Any]:
    """The ``safe_settings`` entry for the attributes SB3 is about to save: each one JSON cannot hold, encoded."""
    encoded: dict[str, Any] = {}
    for key, value in attributes.items():
        if key in TRAINING_CACHES or key == SAFE_SETTINGS_KEY or _is_json(value):
            continue
        if key == "policy_class":
            alias = next((name for name, cls in policy_aliases.items() if cls is value), None)
            encoded[key] = {"__policy__": alias} if alias else {"__unsafe__": f"custom policy {value!r}"}
        else:
            encoded[key] = encode_value(value)
    return {"format": SAFE_SETTINGS_FORMAT, "attributes": encoded}


def read_zip_data(path: str | IO[bytes]) -> dict[str, Any]:
    """The ``data`` JSON of an SB3 zip, parsed as plain JSON (nothing unpickled)."""
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names:
                # a truncated SB3 zip can still open as one of the torch archives it holds (they are zips too)
                raise UnsafeFileError(
                    f"{path} is truncated or damaged, or not an SB3 agent file: it has no 'data' entry (entries: "
                    f"{names[:3]}{' ...' if len(names) > 3 else ''}); save the agent again or restore the file"
                )
            return json.loads(archive.read("data").decode())
    except zipfile.BadZipFile as error:
        raise UnsafeFileError(f"{path} is not a zip file, or is truncated or damaged ({error})") from error
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UnsafeFileError(f"{path}: its 'data' entry is not valid JSON ({error})") from error


def untrusted_custom_objects(path: str | IO[bytes], policy_aliases: dict[str, type]) -> dict[str, Any]:
    """
    ``custom_objects`` for SB3's ``load`` that replace every ``:serialized:`` entry of the file at ``path``.

    :param path: (the path of) an agent zip written by :meth:`sb3_fdmarl.CommA2C.save`
    :param policy_aliases: the policy names the algorithm accepts (``CommA2C.policy_aliases``)
    :raises UnsafeFileError: naming the first entry that only unpickling could restore
    """
    data = read_zip_data(path)
    settings = data.get(SAFE_SETTINGS_KEY)
    if not isinstance(settings, dict) or settings.get("format") != SAFE_SETTINGS_FORMAT:
        raise UnsafeFileError(
            f"{path} has no {SAFE_SETTINGS_KEY!r} of format {SAFE_SETTINGS_FORMAT!r} (saved by another library or an older "
            f"sb3_fdmarl), so its settings could only be unpickled; {TRUST_HINT}"
        )
    attributes = settings.get("attributes")
    if not isinstance(attributes, dict):
        raise UnsafeFileError(f"{path}: {SAFE_SETTINGS_KEY}['attributes'] must be a dict, got {type(attributes).__name__}")
    custom_objects: dict[str, Any] = {}
    for key, value in data.items():
        if not (isinstance(value, dict) and SERIALIZED in value):
            continue
        try:
            custom_objects[key] = _replacement(key, attributes, policy_aliases)
        except UnsafeFileError as error:
            raise UnsafeFileError(f"{path}: {error}") from None
    return custom_objects


def _replacement(key: str, attributes: dict[str, Any], policy_aliases: dict[str, type]) -> Any:
    if key in TRAINING_CACHES:
        return None
    if key not in attributes:
        raise UnsafeFileError(f"entry {key!r} is a pickled object with no safe description; {TRUST_HINT}")
    if key == "policy_class":
        alias = attributes[key].get("__policy__") if isinstance(attributes[key], dict) else None
        if alias not in policy_aliases:
            raise UnsafeFileError(
                f"entry 'policy_class' is not a built-in policy (allowed: {sorted(policy_aliases)}); {TRUST_HINT}"
            )
        return policy_aliases[alias]
    return decode_value(attributes[key], f"entry {key!r}")


SelfAlgorithm = TypeVar("SelfAlgorithm", bound="SafeLoadingMixin")


class SafeLoadingMixin:
    """
    ``save`` and ``load`` of an SB3 algorithm (mixed in before it, e.g. ``class CommA2C(SafeLoadingMixin, A2C)``):
    ``save`` also writes ``safe_settings``; ``load`` defaults to ``trusted=False``, unpickling nothing.
    """

    policy_aliases: ClassVar[dict[str, type]]

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save``, plus a plain-JSON ``safe_settings`` entry that lets :meth:`load` skip every pickle."""
        algorithm: Any = self
        excluded = (set(algorithm._excluded_save_params()) | set(exclude or ())) - set(include or ())
        state_dicts, variables = algorithm._get_torch_save_params()
        excluded |= {name.split(".")[0] for name in (*state_dicts, *variables)}
        attributes = {key: value for key, value in vars(self).items() if key not in excluded}
        self.safe_settings = safe_settings(attributes, self.policy_aliases)
        super().save(path, exclude, include)  # type: ignore[misc]

    @classmethod
    def load(
        cls: type[SelfAlgorithm],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        trusted: bool = False,
        **kwargs: Any,
    ) -> SelfAlgorithm:
        """
        Load an agent file. By default nothing in it is unpickled (see :mod:`sb3_fdmarl.safe_loading`).

        Parameters are SB3's ``BaseAlgorithm.load``'s, plus:

        :param trusted: ``True`` lets SB3 unpickle the file's ``:serialized:`` entries (custom policies, classes or
            schedules outside the safe list, files of older versions); only for files whose origin you trust
        :raises sb3_fdmarl.safe_loading.UnsafeFileError: (a ``ValueError``) when ``trusted=False`` and an entry
            could only be restored by unpickling it; the message names the entry
        """
        if isinstance(path, io.BufferedIOBase):
            path = io.BytesIO(path.read())
        else:
            path = str(path) if os.path.exists(path) or str(path).endswith(".zip") else f"{path}.zip"
        given = custom_objects or {}
        if not trusted:
            replacements = untrusted_custom_objects(path, cls.policy_aliases)
            rewind(path)
            custom_objects = {**replacements, **given}
        if "policy_kwargs" not in given and saved_with_shared_lstm(path):
            # Only such files need their policy_kwargs before SB3 reads them (unpickled once more when trusted).
            stored = custom_objects["policy_kwargs"] if custom_objects and "policy_kwargs" in custom_objects else None
            if stored is None and trusted:
                stored = json_to_data(json.dumps(read_zip_data(path)), given).get("policy_kwargs")
                rewind(path)
            legacy = None if stored is None else legacy_policy_kwargs(path, stored)
            if legacy is not None:
                custom_objects = {**(custom_objects or {}), "policy_kwargs": legacy}
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)  # type: ignore[misc]
