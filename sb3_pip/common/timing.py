"""Where the wall clock of ``learn()`` goes: seconds per phase (planning, critic, reward model, dynamics ...)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from stable_baselines3.common.logger import Logger

__all__ = ["PhaseClock"]


class PhaseClock:
    """
    Cumulative seconds spent in named phases of training. Each phase is timed with :meth:`phase`;
    :meth:`record` writes them to SB3's logger as ``time/<phase>_s`` (shown on the console and in TensorBoard).
    What is not in a phase (environment steps, the replay buffer, SB3's own bookkeeping) is the rest of ``learn()``.
    """

    def __init__(self) -> None:
        #: seconds per phase since the clock was made or :meth:`reset`
        self.seconds: dict[str, float] = {}

    def reset(self) -> None:
        """Start every phase from zero."""
        self.seconds = {}

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Add the block's wall-clock time to the phase ``name`` (also when it raises)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - start)

    def add(self, name: str, seconds: float) -> None:
        """Add ``seconds`` measured elsewhere to the phase ``name``."""
        self.seconds[name] = self.seconds.get(name, 0.0) + seconds

    def record(self, logger: Logger) -> None:
        """Record each phase's seconds as ``time/<phase>_s``."""
        for name, seconds in self.seconds.items():
            logger.record(f"time/{name}_s", round(seconds, 3))
