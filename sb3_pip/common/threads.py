"""The number of torch threads an algorithm's training and prediction run with, set for their duration only."""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import torch as th

__all__ = ["torch_threads", "with_torch_threads"]

F = TypeVar("F", bound=Callable[..., Any])


@contextmanager
def torch_threads(n_threads: int | None) -> Iterator[None]:
    """
    Run the block with ``n_threads`` torch intra-op threads (``torch.set_num_threads``), then give back the number
    the caller had, also when the block raises.

    Small networks run their matrix products fastest on one thread: with more, each tiny product is split across
    threads that wait on each other, and beside another busy process that wait dominates.

    :param n_threads: threads inside the block (``None``: leave torch's setting as it is)
    """
    previous = th.get_num_threads()
    if n_threads is None or n_threads == previous:
        yield
        return
    th.set_num_threads(n_threads)
    try:
        yield
    finally:
        th.set_num_threads(previous)


def with_torch_threads(method: F) -> F:
    """``method`` (of an object with a ``torch_threads`` attribute) run inside :func:`torch_threads`, with the
    method's own signature and docstring."""

    @functools.wraps(method)
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> Any:
        with torch_threads(self.torch_threads):
            return method(self, *args, **kwargs)

    return wrapper  # type: ignore[return-value]
