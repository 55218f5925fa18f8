"""
Files written whole or not at all: each save goes to a temporary file in the target's folder, is flushed to disk and
renamed over the target (``os.replace``, atomic on POSIX and Windows). A process killed at any moment of a save
leaves the previous file, or the new one, never a truncated one.

The temporary file is ``<target>.tmp-<host>-<pid>`` (:func:`temp_path`), for the models, replay buffers and dynamics
files of the library as for the checkpoints and records of the lab; :func:`remove_stale_temp_files` removes those
that processes of this host left when they were killed (a save removes those of its own target).
"""

from __future__ import annotations

import contextlib
import glob
import io
import os
import pathlib
import re
import socket
import warnings
from collections.abc import Callable
from typing import Any

from sb3_pip.utils.processes import pid_alive

__all__ = ["TEMP_NAME", "is_path", "remove_stale_temp_files", "save_path", "temp_path", "write_atomically"]

#: The end of a temporary file's name, ``.tmp-<host>-<pid>``: the machine and the process writing it.
TEMP_NAME = re.compile(r"\.tmp-(?P<host>.+)-(?P<pid>\d+)$")


def is_path(path: Any) -> bool:
    """Whether ``path`` names a file (a ``str`` or ``os.PathLike``), as opposed to a file-like object."""
    return isinstance(path, (str, os.PathLike))


def save_path(path: str | os.PathLike, suffix: str | None = None) -> pathlib.Path:
    """
    The file a save to ``path`` writes, by SB3's rule (``open_path``): ``suffix`` is added to a name that has none
    (``"model"`` -> ``"model.zip"``), and a path that is a folder becomes ``<path>_2``, with a warning.

    :param path: the path given to ``save``
    :param suffix: the suffix without its dot (``"zip"``, ``"pkl"``), or ``None`` to keep the name as given
    :return: the target file
    """
    target = pathlib.Path(path)
    if suffix and target.suffix == "":
        target = pathlib.Path(f"{target}.{suffix}")
    if target.is_dir():
        warnings.warn(f"Path '{target}' is a folder. Will save instead to {target}_2", stacklevel=3)
        target = pathlib.Path(f"{target}_2")
    return target


def temp_path(target: str | os.PathLike) -> pathlib.Path:
    """The temporary file this process writes ``target`` through: ``<target>.tmp-<host>-<pid>``."""
    return pathlib.Path(f"{os.fspath(target)}.tmp-{socket.gethostname()}-{os.getpid()}")


def remove_stale_temp_files(folder: str | os.PathLike, name: str | None = None) -> list[pathlib.Path]:
    """
    Remove the temporary files (:func:`temp_path`) in ``folder`` that a process of this host left when it ended
    before renaming them (a save killed midway); those of live processes and of other hosts stay.

    :param folder: the folder to look in (not recursively; a missing one holds none)
    :param name: only the temporary files of this file name (default: those of every file)
    :return: the files removed
    """
    host = socket.gethostname()
    pattern = f"{glob.escape(name)}.tmp-*" if name is not None else "*.tmp-*"
    removed = []
    with contextlib.suppress(OSError):
        for candidate in pathlib.Path(folder).glob(pattern):
            match = TEMP_NAME.search(candidate.name)
            if match and match["host"] == host and candidate.is_file() and not pid_alive(int(match["pid"])):
                with contextlib.suppress(FileNotFoundError):
                    candidate.unlink()
                    removed.append(candidate)
    return removed


def _fsync_path(path: str | os.PathLike, directory: bool = False) -> None:
    """Flush a file (or a folder's entries) to disk; folders that cannot be opened (Windows) are skipped."""
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


def _explained(error: OSError, target: pathlib.Path, what: str) -> OSError:
    """The same kind of error, saying which file could not be saved and why."""
    reason = error.strerror or str(error)
    message = f"Cannot save {what} to {os.fspath(target)!r}: {reason} ({error.filename or target})."
    return type(error)(error.errno, message) if error.errno is not None else type(error)(message)


def write_atomically(
    path: str | os.PathLike | io.IOBase,
    write: Callable[[Any], None],
    suffix: str | None = None,
    what: str = "the file",
    mode: str | None = None,
) -> pathlib.Path | None:
    """
    Call ``write`` so that ``path`` ends up holding all it wrote, or what it held before.

    A file-like ``path`` is passed to ``write`` as it is (the caller owns it). A path: ``write`` gets the path of a
    temporary file in the target's folder (created, with missing parent folders, as SB3's saves do), which is then
    flushed to disk and renamed over the target, and the folder flushed; on an error the temporary file is removed.
    With a ``mode``, ``write`` gets the temporary file opened in it instead of its path: ``torch.save`` is given the
    file so (``mode="wb"``), for its own file writer reports a failed write (a full disk) as a ``RuntimeError``
    (``[enforce fail at inline_container.cc]``) without the path or the reason, where a Python file raises the OS's
    ``OSError``, which this function names the target in.

    :param path: the target (see :func:`save_path`) or a file-like object
    :param write: writes the content to the path (a ``str``) or file-like object it is given
    :param suffix: the suffix a name without one gets (``"zip"``, ``"pkl"``; ``None``: none)
    :param what: what is saved, for error messages (``"the model"``)
    :param mode: ``"wb"`` or ``"w"`` (UTF-8): ``write`` gets the temporary file open (default: its path)
    :return: the file written, ``None`` for a file-like ``path``
    :raises OSError: of the original kind (``PermissionError``, ``NotADirectoryError`` ...), naming the target
    """
    if not is_path(path):
        write(path)
        return None
    target = save_path(path, suffix)  # type: ignore[arg-type]
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise _explained(error, target, what) from error
    remove_stale_temp_files(target.parent, target.name)
    tmp = temp_path(target)
    try:
        # created here (the umask applies, as for a plain open), so that an unwritable folder is reported by name
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666))
    except OSError as error:
        raise _explained(error, target, what) from error
    try:
        if mode is None:
            write(os.fspath(tmp))
        else:
            with open(tmp, mode, encoding=None if "b" in mode else "utf-8") as file:
                write(file)
        _fsync_path(tmp)
        os.replace(tmp, target)
    except OSError as error:
        raise _explained(error, target, what) from error
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
    _fsync_path(target.parent, directory=True)
    return target
