"""
Schedules of the planners' hyper-parameters, and the argument validators every planner shares.

An exploration hyper-parameter such as the population size ``n_particles`` or ``n_iterations`` is an int or an
SB3-style schedule ``progress_remaining (1.0 -> 0.0) -> number`` (:data:`IntSchedule`); a planner checks it once with
:func:`check_int_or_schedule` and turns it into the int it uses with :func:`evaluate_int_schedule` (a planner
declares its scheduled hyper-parameters in :attr:`~sb3_pip.common.planners.base.BasePlanner.schedules`, and
:meth:`~sb3_pip.common.planners.base.BasePlanner.update_progress` does that for all of them).
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from typing import Any

from sb3_pip.common.checks import check_real

__all__ = [
    "IntSchedule",
    "LinearSchedule",
    "check_at_most",
    "check_int",
    "check_int_or_schedule",
    "check_number",
    "evaluate_int_schedule",
    "is_int",
    "linear_schedule",
]

#: An integer hyper-parameter, or an SB3-style schedule ``progress_remaining (1.0 -> 0.0) -> number``.
IntSchedule = int | Callable[[float], float]


class LinearSchedule:
    """
    Linear schedule from ``start`` to ``end`` (SB3's ``get_linear_fn`` as a picklable object).

    It is called with ``progress_remaining``, which goes from 1.0 (start of training) to 0.0 (end). The value moves
    linearly from ``start`` to ``end`` over the first ``end_fraction`` of training and stays at ``end`` afterwards.

    :param start: value at ``progress_remaining == 1``
    :param end: value from ``progress_remaining == 1 - end_fraction`` on
    :param end_fraction: fraction of training over which the value changes, in ``(0, 1]``
    """

    def __init__(self, start: float, end: float, end_fraction: float = 1.0) -> None:
        if not 0.0 < end_fraction <= 1.0:
            raise ValueError(f"`end_fraction` must be in (0, 1], got {end_fraction!r}.")
        self.start = float(start)
        self.end = float(end)
        self.end_fraction = float(end_fraction)

    def __call__(self, progress_remaining: float) -> float:
        """
        :param progress_remaining: remaining fraction of training, from 1.0 to 0.0
        :return: the scheduled value
        """
        progress = 1.0 - float(progress_remaining)
        if progress >= self.end_fraction:
            return self.end
        return self.start + progress * (self.end - self.start) / self.end_fraction

    def __repr__(self) -> str:
        return f"{type(self).__name__}(start={self.start}, end={self.end}, end_fraction={self.end_fraction})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LinearSchedule):
            return NotImplemented
        return (self.start, self.end, self.end_fraction) == (other.start, other.end, other.end_fraction)

    def __hash__(self) -> int:
        return hash((self.start, self.end, self.end_fraction))


def linear_schedule(start: float, end: float, end_fraction: float = 1.0) -> LinearSchedule:
    """
    Linear schedule from ``start`` to ``end`` reached after ``end_fraction`` of training (picklable).

    :param start: value at the start of training (``progress_remaining == 1``)
    :param end: final value
    :param end_fraction: fraction of training after which the value stays at ``end``, in ``(0, 1]``
    :return: a callable ``progress_remaining -> value``
    """
    return LinearSchedule(start, end, end_fraction)


def is_int(value: Any) -> bool:
    """
    :param value: any value
    :return: whether ``value`` is an integer (``bool`` excluded)
    """
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def check_int(value: Any, name: str, minimum: int, hint: str = "") -> int:
    """
    Check an integer argument.

    :param value: the argument
    :param name: its name, for the error message
    :param minimum: smallest allowed value
    :param hint: text appended to the error message (e.g. ``": a plan needs at least one step"``)
    :return: ``value`` as an ``int``
    :raises ValueError: if ``value`` is not an int ``>= minimum``
    """
    if not is_int(value) or value < minimum:
        raise ValueError(f"`{name}` must be an int >= {minimum}, got {value!r}{hint}.")
    return int(value)


def check_int_or_schedule(value: Any, name: str, minimum: int) -> None:
    """
    Check a hyper-parameter that is an int or a schedule (a schedule is checked when it is evaluated).

    :param value: the argument
    :param name: its name, for the error message
    :param minimum: smallest allowed int
    :raises ValueError: if ``value`` is neither callable nor an int ``>= minimum``
    """
    if callable(value):
        return
    if not is_int(value) or value < minimum:
        raise ValueError(f"`{name}` must be an int >= {minimum} or a schedule `progress_remaining -> number`, got {value!r}.")


def evaluate_int_schedule(value: IntSchedule, progress_remaining: float, name: str, minimum: int) -> int:
    """
    The int an int-or-schedule hyper-parameter takes at ``progress_remaining``: a schedule's value is rounded and
    floored at ``minimum``.

    :param value: an int or a schedule ``progress_remaining -> number``
    :param progress_remaining: remaining fraction of training, from 1.0 (start) to 0.0 (end)
    :param name: the hyper-parameter's name, for the error message
    :param minimum: floor of the scheduled value
    :return: the int to use
    :raises ValueError: if the schedule returns something that is not a finite number
    """
    if not callable(value):
        return int(value)
    raw = value(progress_remaining)
    try:
        number = float(raw)
        rounded = round(number)
    except (TypeError, ValueError, OverflowError) as error:
        raise ValueError(
            f"The schedule of `{name}` returned {raw!r} at progress {progress_remaining}: not a number."
        ) from error
    return max(minimum, int(rounded))


def check_number(value: Any, name: str, low: float | None = None, high: float | None = None, **bounds: Any) -> float:
    """
    :func:`~sb3_pip.common.checks.check_real` for a planner's hyper-parameter: the same check, with the name in
    backquotes in the error message.

    :param value: the argument
    :param name: its name, for the error message
    :param low: lower bound (``None``: none)
    :param high: upper bound (``None``: none)
    :param bounds: ``low_open``, ``high_open`` and ``hint`` of :func:`~sb3_pip.common.checks.check_real`
    :return: ``value`` as a ``float``
    :raises ValueError: if ``value`` is not such a number
    """
    return check_real(value, f"`{name}`", low, high, **bounds)


def check_at_most(value: int, name: str, limit: IntSchedule, limit_name: str) -> None:
    """
    Check that an int argument does not exceed another one (skipped when ``limit`` is a schedule: planners then use
    ``min(value, current limit)``).

    :param value: the argument (an int)
    :param name: its name
    :param limit: the other argument, an int or a schedule
    :param limit_name: its name
    :raises ValueError: if ``limit`` is an int and ``value > limit``
    """
    if is_int(limit) and value > limit:
        raise ValueError(f"`{name}` ({value}) must be <= `{limit_name}` ({limit}): lower it.")
