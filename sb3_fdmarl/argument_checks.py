"""Checks of argument values shared across the package (integers, seeds, env builders): one clear error per bad value."""

import numbers
from collections.abc import Sequence
from typing import TypeGuard, TypeVar

import numpy as np

Choice = TypeVar("Choice")
MAX_SEED = 2**32 - 1
"""The largest seed NumPy's legacy generator (and so SB3's ``set_random_seed``) accepts."""


def is_integer(value: object) -> TypeGuard[int]:
    """Whether ``value`` is an integer (Python or NumPy), not a ``bool``."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_flag(name: str, value: object) -> bool:
    """``value`` as a ``bool``, or a one-line ``ValueError`` unless it is ``True`` or ``False`` (NumPy's included)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def check_choice(name: str, value: Choice, allowed: Sequence[Choice]) -> Choice:
    """``value``, or a one-line ``ValueError`` naming the ``allowed`` values unless it is one of them."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return value


def check_seed(seed: object, n_derived: int = 1, name: str = "seed", maximum: int | None = MAX_SEED) -> None:
    """
    Raise a one-line ``ValueError`` unless ``seed`` is ``None`` or an integer ``>= 0`` whose derived seeds
    ``seed .. seed + n_derived - 1`` stay at most ``maximum``.

    :param seed: the seed to check
    :param n_derived: how many consecutive seeds are derived from it (agent ``k`` gets ``seed + k``, ...)
    :param name: the argument's name in the message
    :param maximum: the largest seed allowed (``None``: no limit)
    """
    if seed is None:
        return
    if not is_integer(seed) or seed < 0:
        raise ValueError(f"{name} must be None or an integer >= 0, got {seed!r}")
    if maximum is not None and int(seed) + n_derived - 1 > maximum:
        raise ValueError(
            f"{name}={seed} is too large: {n_derived} seeds are derived from it ({name} + 0 .. {name} + {n_derived - 1}), "
            f"all of which must be <= {maximum}"
        )


def check_env_fn(env_fn: object) -> None:
    """Raise a one-line ``ValueError`` unless ``env_fn`` is a callable (it builds one env per call)."""
    if not callable(env_fn):
        raise ValueError(f"env_fn must be a callable that builds one env (e.g. a lambda), got {type(env_fn).__name__}")
