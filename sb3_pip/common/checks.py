"""Checks of constructor arguments: each raises a ``ValueError`` naming the argument, what it got and what it takes."""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import torch as th
from torch import nn

__all__ = [
    "build_with",
    "check_action_bounds",
    "check_activation",
    "check_bool",
    "check_device",
    "check_int_arg",
    "check_keywords",
    "check_kwargs",
    "check_layers",
    "check_learning_rate",
    "check_real",
    "in_range",
    "non_finite_rows",
]


def _fail(name: str, expected: str, value: Any, hint: str) -> ValueError:
    return ValueError(f"{name} must be {expected}, got {value!r}{hint}.")


def check_bool(value: Any, name: str, hint: str = "") -> bool:
    """``value`` if it is a bool (numpy's too), else a ``ValueError``."""
    if not isinstance(value, bool) and type(value).__name__ != "bool_":
        raise _fail(name, "True or False", value, hint)
    return bool(value)


def check_int_arg(value: Any, name: str, minimum: int | None = None, hint: str = "", allow_none: bool = False) -> Any:
    """``value`` if it is an int (not a bool) ``>= minimum`` (or ``None`` with ``allow_none``), else a ``ValueError``."""
    if allow_none and value is None:
        return None
    valid = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not valid or (minimum is not None and value < minimum):
        expected = "an int" + ("" if minimum is None else f" >= {minimum}") + (" or None" if allow_none else "")
        raise _fail(name, expected, value, hint)
    return int(value)


def in_range(
    value: Any, low: float | None = None, high: float | None = None, *, low_open: bool = False, high_open: bool = False
) -> bool:
    """Whether ``value`` is a finite real number (not a bool) within ``low`` and ``high`` (``None``: no bound on that
    side; the bound itself excluded with ``low_open`` / ``high_open``)."""
    if not (isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)):
        return False
    if low is not None and not (value > low if low_open else value >= low):
        return False
    return high is None or (value < high if high_open else value <= high)


def check_real(
    value: Any,
    name: str,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    hint: str = "",
) -> float:
    """
    Check a real-valued argument: finite and within ``[low, high]`` (an open end with ``low_open`` / ``high_open``;
    ``None``: unbounded on that side).

    :param value: the argument
    :param name: its name, as the error message shows it
    :param low: lower bound (``None``: none)
    :param high: upper bound (``None``: none)
    :param low_open: whether ``low`` itself is excluded
    :param high_open: whether ``high`` itself is excluded
    :param hint: text appended to the error message (how to fix it)
    :return: ``value`` as a ``float``
    :raises ValueError: if ``value`` is not such a number, naming the range
    """
    if in_range(value, low, high, low_open=low_open, high_open=high_open):
        return float(value)
    if low is not None and high is not None:
        interval = f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    elif low is not None:
        interval = f"{'>' if low_open else '>='} {low:g}"
    elif high is not None:
        interval = f"{'<' if high_open else '<='} {high:g}"
    else:
        interval = ""
    raise _fail(name, f"a finite number {interval}".rstrip(), value, hint)


def check_learning_rate(value: Any, name: str) -> None:
    """A learning rate: a finite number >= 0 (0: no learning, as rl-zoo's ``enjoy`` loads models), or a schedule (a
    callable of the remaining progress)."""
    if callable(value):
        return
    check_real(value, name, 0.0, hint=": e.g. 1e-3, or a schedule progress_remaining -> rate")


def check_kwargs(value: Any, name: str) -> dict[str, Any]:
    """A dict of keyword arguments with string keys, or ``None`` (an empty dict)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not all(isinstance(key, str) for key in value):
        raise _fail(name, "a dict of keyword arguments (or None)", value, f": e.g. {name}=dict(...)")
    return dict(value)


def check_layers(value: Any, name: str, allow_empty: bool = True) -> list[int]:
    """Hidden layer sizes: a list or tuple of ints >= 1."""
    valid = isinstance(value, (list, tuple)) and all(
        isinstance(n, numbers.Integral) and not isinstance(n, bool) and n >= 1 for n in value
    )
    if not valid or (not allow_empty and not value):
        raise _fail(name, "a list of hidden layer sizes (ints >= 1)", value, ": e.g. [256, 256]")
    return [int(n) for n in value]


def check_activation(value: Any, name: str) -> type[nn.Module]:
    """An activation: a ``torch.nn.Module`` subclass (the class, not an instance)."""
    if not (isinstance(value, type) and issubclass(value, nn.Module)):
        hint = ": pass the class, e.g. torch.nn.ReLU (not torch.nn.ReLU())" if isinstance(value, nn.Module) else ""
        raise _fail(name, "a torch.nn.Module class such as torch.nn.ReLU", value, hint)
    return value


def check_device(value: Any, name: str = "device", allow_auto: bool = False) -> th.device | str:
    """A ``torch.device`` or its name (``"auto"`` too with ``allow_auto``), returned as given; else a ``ValueError``."""
    if allow_auto and isinstance(value, str) and value == "auto":
        return value
    try:
        th.device(value)
    except (TypeError, RuntimeError) as error:
        names = "'auto', 'cpu', 'cuda', 'cuda:0'" if allow_auto else "'cpu', 'cuda', 'cuda:0'"
        raise ValueError(f"`{name}` must be a torch.device or its name ({names}), got {value!r}.") from error
    return value


def check_keywords(cls: Any, kwargs: Mapping[str, Any], name: str, supplied: Iterable[str] = ()) -> None:
    """
    A ``ValueError`` naming the keys of ``kwargs`` (the argument ``name``) that ``cls`` has no constructor argument
    of, with the arguments it has but those in ``supplied`` (given by the caller, not by ``kwargs``). Nothing is
    checked for a constructor that takes ``**kwargs``.
    """
    parameters = inspect.signature(cls).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()):
        return
    unknown = sorted(set(kwargs) - set(parameters))
    if unknown:
        valid = [key for key, p in parameters.items() if key not in supplied and p.kind is not p.VAR_POSITIONAL]
        raise ValueError(
            f"{name} has {', '.join(map(repr, unknown))}, which {cls.__name__} takes no argument of: its arguments "
            f"are {', '.join(valid)}."
        )


def non_finite_rows(data: th.Tensor) -> list[int]:
    """The rows of a batch ``(n, ...)`` that hold a NaN or an infinite value (empty where every value is finite)."""
    finite = th.isfinite(data.reshape(len(data), -1)).all(dim=1)
    return [] if bool(finite.all()) else (~finite).nonzero().flatten().tolist()


def build_with(cls: Any, name: str, *args: Any, **kwargs: Any) -> Any:
    """``cls(*args, **kwargs)``, with a ``ValueError`` naming the argument ``name`` whose keywords ``cls`` refuses."""
    try:
        return cls(*args, **kwargs)
    except TypeError as error:
        raise ValueError(f"{name} do not fit {cls.__name__}: {error}. Pass only that class's keyword arguments.") from error


def _dimensions(indices: np.ndarray, low: np.ndarray, high: np.ndarray) -> str:
    """``dimension(s) [1, 3] (low=[0.0, 2.0], high=[0.0, 2.0])``: the dimensions and their bounds, for messages."""
    return f"dimension(s) {indices.tolist()} (low={low[indices].tolist()}, high={high[indices].tolist()})"


def check_action_bounds(action_space: Any, name: str) -> None:
    """
    A ``ValueError`` unless every dimension of a ``Box`` action space has finite bounds with ``low < high``: actions
    are searched within the bounds and scaled to ``[-1, 1]`` by their width (``2 (a - low) / (high - low) - 1``),
    which must be > 0.

    :param action_space: the 1-D ``gymnasium.spaces.Box`` of actions
    :param name: who needs the bounds, as the error message names it (``"PIP"``)
    :raises ValueError: naming the dimensions at fault, their bounds and the fix
    """
    low = np.asarray(action_space.low, dtype=np.float64).reshape(-1)
    high = np.asarray(action_space.high, dtype=np.float64).reshape(-1)
    infinite = np.flatnonzero(~(np.isfinite(low) & np.isfinite(high)))
    if infinite.size:
        raise ValueError(
            f"{name} needs finite action bounds, got {action_space}: {_dimensions(infinite, low, high)} are not finite. "
            "Declare the range of actions the environment accepts as its action_space's low and high (actions are "
            "searched and scaled within them)."
        )
    inverted = np.flatnonzero(low > high)
    if inverted.size:
        raise ValueError(
            f"{name} needs action bounds with low < high, got {action_space}: {_dimensions(inverted, low, high)} have "
            "low > high. Swap the bounds of those dimensions in the environment's action_space."
        )
    constant = np.flatnonzero(low == high)
    if constant.size:
        kept = np.flatnonzero(low < high)
        fixed = low[constant].tolist()
        positions = (constant - np.arange(constant.size)).tolist()  # where np.insert puts them back into a kept action
        wrapper = (
            f"gymnasium.wrappers.TransformAction(env, lambda a: np.insert(a, {positions}, {fixed}), "
            f"gymnasium.spaces.Box(np.float32({low[kept].tolist()}), np.float32({high[kept].tolist()})))"
        )
        problem = (
            f"{name} needs action bounds with low < high in every dimension, got {action_space}: "
            f"{_dimensions(constant, low, high)} have low == high, a single value: a width of zero, which actions "
            "cannot be scaled to [-1, 1] by."
        )
        if not kept.size:
            raise ValueError(f"{problem} Every action is the same, so there is nothing to choose: widen the bounds.")
        raise ValueError(
            f"{problem} If the environment accepts only that value there, remove those dimensions with a wrapper that "
            f"takes the other dimensions and inserts the constants, e.g. {wrapper}; if it accepts other values, widen "
            "the bounds of those dimensions to them."
        )
