"""Early, one-line errors for env keyword arguments: unknown names and values of the wrong type, read off the
entry point's signature and type hints (the env's own checks then judge ranges)."""

import inspect
import math
import numbers
import types
import typing
from collections.abc import Callable
from typing import Any

import numpy as np


def _describe(hint: Any) -> str:
    if hint is type(None):
        return "None"
    if typing.get_origin(hint) is typing.Literal:
        return " or ".join(repr(choice) for choice in typing.get_args(hint))
    if hint is float:
        return "a finite float"
    if isinstance(hint, type):
        return hint.__name__
    return str(hint).replace("typing.", "")


def _matches(value: Any, hint: Any) -> bool:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return True
    if hint is type(None) or hint is None:
        return value is None
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, option) for option in args)
    if origin is typing.Literal:
        return any(value == choice and type(value) is type(choice) for choice in args)
    if hint is bool:
        return isinstance(value, (bool, np.bool_))
    if hint is int:
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if hint is float:
        real = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
        return real and math.isfinite(float(value))
    if hint is str:
        return isinstance(value, str)
    if origin is tuple:
        if not isinstance(value, (tuple, list)):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_matches(item, args[0]) for item in value)
        return len(value) == len(args) and all(_matches(item, arg) for item, arg in zip(value, args, strict=True))
    return True  # a hint this check does not know: left to the env


def _only_var_keywords(function: Callable[..., Any]) -> bool:
    try:
        parameters = inspect.signature(function).parameters.values()
    except (TypeError, ValueError):
        return False
    return all(p.kind in (inspect.Parameter.VAR_KEYWORD, inspect.Parameter.VAR_POSITIONAL) for p in parameters)


def check_env_kwargs(env_id: str, factory: Callable[..., Any], kwargs: dict[str, Any], raw_env: Any = None) -> None:
    """
    Raise a one-line ``ValueError`` for a keyword argument ``factory`` does not take or whose value does not match
    its type hint (``float`` must also be finite). A factory that takes only ``**kwargs`` is checked against
    ``raw_env`` where given (the class PettingZoo's ``parallel_wrapper_fn`` wraps), else not at all.

    :param env_id: the id named in the error
    :param factory: the env class or function ``make`` calls
    :param kwargs: the keyword arguments about to be passed
    :param raw_env: the env class behind a ``**kwargs`` factory (the ``raw_env`` of its module), if any
    """
    target = factory.__init__ if isinstance(factory, type) else factory  # type: ignore[misc]
    if not isinstance(factory, type) and isinstance(raw_env, type) and _only_var_keywords(factory):
        target = raw_env.__init__  # type: ignore[misc]
    try:
        signature = inspect.signature(target)
        hints = typing.get_type_hints(target)
    except (TypeError, ValueError, NameError):
        return
    parameters = {name: p for name, p in signature.parameters.items() if name != "self"}
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
    allowed = sorted(name for name, p in parameters.items() if p.kind is not inspect.Parameter.VAR_KEYWORD)
    for name, value in kwargs.items():
        if name not in parameters:
            if takes_any:
                continue
            raise ValueError(f"{env_id}: unknown env keyword argument {name!r}; allowed: {allowed}")
        if name in hints and not _matches(value, hints[name]):
            raise ValueError(f"{env_id}: env keyword argument {name}={value!r} must be {_describe(hints[name])}")
