"""
Launchers execute runs: a function applied to each run spec, the outcomes yielded as runs end. :class:`LocalLauncher`
runs them in local processes; a launcher for a cluster implements :meth:`Launcher.launch` alike.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import signal
import sys
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from sb3_pip.experiments.specs import RunSpec
from sb3_pip.utils.processes import exit_with_parent

RunFunction = Callable[[RunSpec], dict[str, Any]]


@dataclass
class Outcome:
    """
    What became of a run.

    :param spec: the run
    :param record: what the function returned (``None`` if it failed)
    :param error: why it failed (``"ValueError: ..."``; ``None`` if it returned)
    :param seconds: wall-clock time from its start to its end
    """

    spec: RunSpec
    record: dict[str, Any] | None
    error: str | None
    seconds: float


class Launcher(ABC):
    """Executes ``function(spec)`` for every run spec, wherever it runs them."""

    @abstractmethod
    def launch(
        self, function: RunFunction, specs: Sequence[RunSpec], on_start: Callable[[RunSpec], None] | None = None
    ) -> Iterator[Outcome]:
        """
        Start the runs (in the order given) and yield each one's outcome when it ends. A run that raises is a failed
        outcome (its traceback goes to stderr); an interruption (``KeyboardInterrupt``) stops every run and is raised.

        :param function: a module-level function of a run spec, e.g. :func:`sb3_pip.experiments.runner.execute`
        :param specs: the runs
        :param on_start: called with each spec when its run starts
        """


def _failure(error: BaseException) -> str:
    traceback.print_exception(error, file=sys.stderr)
    return f"{type(error).__name__}: {error}"


def _raise_exit(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


def _child(function: RunFunction, spec: RunSpec, connection: multiprocessing.connection.Connection) -> None:
    # a terminated run unwinds through Python, so that a subprocess it runs is killed with it; it is terminated when
    # the launching process ends, even by kill -9
    signal.signal(signal.SIGTERM, _raise_exit)
    exit_with_parent()
    try:
        result: tuple[dict[str, Any] | None, str | None] = (function(spec), None)
    except Exception as error:
        result = (None, _failure(error))
    connection.send(result)
    connection.close()


class LocalLauncher(Launcher):
    """
    Runs on this machine: one after another in this process when ``jobs`` is 1, else ``jobs`` child processes at a
    time, one per run (terminated if the launch is interrupted).

    :param jobs: how many runs at a time
    """

    def __init__(self, jobs: int = 1) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1, got {jobs}")
        self.jobs = jobs

    def launch(
        self, function: RunFunction, specs: Sequence[RunSpec], on_start: Callable[[RunSpec], None] | None = None
    ) -> Iterator[Outcome]:
        on_start = on_start or (lambda spec: None)
        if self.jobs == 1 or len(specs) <= 1:
            for spec in specs:
                on_start(spec)
                start = time.monotonic()
                try:
                    record, error = function(spec), None
                except Exception as exception:
                    record, error = None, _failure(exception)
                yield Outcome(spec, record, error, time.monotonic() - start)
            return
        pending = list(specs)
        running: dict[multiprocessing.connection.Connection, tuple[multiprocessing.Process, RunSpec, float]] = {}
        try:
            while pending or running:
                while pending and len(running) < self.jobs:
                    spec = pending.pop(0)
                    on_start(spec)
                    reader, writer = multiprocessing.Pipe(duplex=False)
                    process = multiprocessing.Process(target=_child, args=(function, spec, writer))
                    process.start()
                    writer.close()
                    running[reader] = (process, spec, time.monotonic())
                for reader in multiprocessing.connection.wait(list(running)):
                    process, spec, start = running.pop(reader)  # type: ignore[index]
                    try:
                        record, error = reader.recv()
                    except EOFError:  # the process died before it could answer
                        record, error = None, None
                    process.join()
                    if record is None and error is None:
                        error = f"the run's process exited with status {process.exitcode}"
                    yield Outcome(spec, record, error, time.monotonic() - start)
        except BaseException:
            for process, _, _ in running.values():
                process.terminate()
            for process, _, _ in running.values():
                process.join(30)
                if process.is_alive():
                    process.kill()
            raise
