"""
Process lifetimes of the pipeline's runs: a run's processes end with the process that started them, and a run folder
is written by one live process tree at a time.

- :func:`exit_with_parent`: a child terminates itself (``SIGTERM``) when its parent ends, even by ``kill -9``;
  ``sb3-pip`` does so when started with :data:`PARENT_PID_ENV` set (the ``"zoo"`` trainer sets it).
- :func:`terminate_on_signals`: ``SIGTERM`` and ``SIGHUP`` unwind the main thread as ``SystemExit``, so that a
  subprocess started with ``subprocess.run`` or terminated by a launcher ends with it.
- :class:`FolderLock`: an exclusive ``flock`` on a lock file that records who holds it; the kernel releases it when
  every process holding it has ended, so a lock is never stale.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: ``sb3-pip`` started with this variable set to its parent's pid ends when that process ends.
PARENT_PID_ENV = "SB3_PIP_PARENT_PID"


def _terminate_self() -> None:
    os.kill(os.getpid(), signal.SIGTERM)


def exit_with_parent(parent_pid: int | None = None, interval: float = 0.5) -> None:
    """
    Send ``SIGTERM`` to this process when its parent ends (a daemon thread watches it).

    A ``multiprocessing`` child watches its parent process's sentinel (exact, whatever the start method); any other
    process polls every ``interval`` seconds whether it was re-parented, i.e. its parent ended. If ``parent_pid`` is
    given and is not the parent any more when this is called, the parent has already ended and the signal is sent at
    once.

    :param parent_pid: the pid of the parent that started this process (default: the current parent)
    :param interval: seconds between two looks at the parent pid
    """
    parent = multiprocessing.parent_process()
    if parent is not None and parent_pid is None:

        def watch() -> None:
            parent.join()
            _terminate_self()

    else:
        expected = os.getppid() if parent_pid is None else parent_pid
        if os.getppid() != expected:
            _terminate_self()
            return

        def watch() -> None:
            while os.getppid() == expected:
                time.sleep(interval)
            _terminate_self()

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _raise_exit(signum: int, frame: Any) -> None:
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def terminate_on_signals() -> Iterator[None]:
    """
    Within the block, ``SIGTERM`` and ``SIGHUP`` raise ``SystemExit(128 + signal)`` in the main thread (the previous
    handlers come back after it; an ignored signal stays ignored): ``finally`` blocks run, and ``subprocess.run`` kills
    its child on the way out. Outside the main thread this does nothing (Python delivers signals to the main thread
    only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signums = [getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)]
    # a signal the process ignores stays ignored (``nohup sb3-pip reproduce ...`` outlives its terminal)
    signums = [signum for signum in signums if signal.getsignal(signum) is not signal.SIG_IGN]
    previous = {signum: signal.signal(signum, _raise_exit) for signum in signums}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists on this machine (a zombie counts as ended)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    with contextlib.suppress(OSError):
        # /proc/<pid>/stat: "pid (name) state ...": Z is a process that ended and was not yet waited for
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat[stat.rindex(")") + 2] != "Z"
    return True


class FolderLocked(RuntimeError):
    """A run folder is locked by a live process."""


class FolderLock:
    """
    An exclusive lock on a file (``flock``; POSIX), held from :meth:`acquire` to :meth:`release`, and by every child
    that inherits :attr:`fileno` (``pass_fds``): while any of them lives, the lock is held. The file records the
    holder (``pid``, ``host``, ``started`` and what :meth:`record` adds) for the message of :class:`FolderLocked`.

    :param path: the lock file (created if missing; it stays after :meth:`release`)
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._fd: int | None = None

    @property
    def fileno(self) -> int:
        """The locked file descriptor (give it to a child with ``pass_fds`` to hold the lock while the child lives)."""
        if self._fd is None:
            raise RuntimeError(f"{self.path} is not locked")
        return self._fd

    def holder(self) -> dict[str, Any]:
        """What the lock file says about its holder (empty if it says nothing readable)."""
        try:
            holder = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        return holder if isinstance(holder, dict) else {}

    def acquire(self) -> FolderLock:
        """Lock the file, or raise :class:`FolderLocked` naming the live holder (without ``fcntl``, e.g. on Windows,
        the file records the holder but locks nothing)."""
        try:
            import fcntl
        except ImportError:
            fcntl = None
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            holder = self.holder()
            pids = ", ".join(f"{key} {value}" for key, value in holder.items() if key.endswith("pid")) or "unknown pid"
            raise FolderLocked(
                f"{self.path.parent} is in use by a live process ({pids} on {holder.get('host', 'unknown host')}, "
                f"since {holder.get('started', '?')}): wait for it to end or stop it, then run again"
            ) from None
        self._fd = fd
        self.record()
        return self

    def record(self, **info: Any) -> None:
        """Write the holder into the lock file: this process's pid, the host, the time, and ``info`` (e.g. a child's pid)."""
        holder = {"pid": os.getpid(), **info, "host": socket.gethostname(), "started": time.strftime("%Y-%m-%d %H:%M:%S")}
        os.ftruncate(self.fileno, 0)
        os.lseek(self.fileno, 0, os.SEEK_SET)
        os.write(self.fileno, json.dumps(holder).encode())

    def release(self) -> None:
        """Unlock (children that inherited the descriptor keep holding the lock while they live)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc_info: Any) -> None:
        self.release()
