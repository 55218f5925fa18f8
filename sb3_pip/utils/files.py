"""
Files written whole or not at all: each save goes to a temporary file in the target's folder, is flushed to disk and
renamed over the target (``os.replace``, atomic on POSIX and Windows). A process killed at any moment of a save
leaves the previous file, or the new one, never a truncated one.

The temporary file is ``<target>.tmp-<host>-<pid>``, the name the command line's checkpoints use, so the cleanup of
temporary files left by killed processes finds both; a save also removes such files of its own target left by
processes of this host that have ended.
"""

from __future__ import annotations

import contextlib
import io
import os
import pathlib
import re
import socket
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["is_path", "save_path", "write_atomically"]

_TEMP_SUFFIX = re.compile(r"\.tmp-(?P<host>.+)-(?P<pid>\d+)$")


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


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _remove_stale_temp_files(target: pathlib.Path) -> None:
    """Remove ``<target>.tmp-<host>-<pid>`` files of this host whose process has ended (a save killed midway)."""
    host = socket.gethostname()
    with contextlib.suppress(OSError):
        for candidate in target.parent.glob(f"{glob_escape(target.name)}.tmp-*"):
            match = _TEMP_SUFFIX.search(candidate.name)
            if match and match["host"] == host and candidate.is_file() and not _pid_alive(int(match["pid"])):
                with contextlib.suppress(FileNotFoundError):
                    candidate.unlink()


def glob_escape(name: str) -> str:
    """``name`` with the glob patterns' special characters escaped."""
    return re.sub(r"([*?\[])", r"[\1]", name)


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
) -> pathlib.Path | None:
    """
    Call ``write`` so that ``path`` ends up holding all it wrote, or what it held before.

    A file-like ``path`` is passed to ``write`` as it is (the caller owns it). A path: ``write`` gets the path of a
    temporary file in the target's folder (created, with missing parent folders, as SB3's saves do), which is then
    flushed to disk and renamed over the target, and the folder flushed; on an error the temporary file is removed.

    :param path: the target (see :func:`save_path`) or a file-like object
    :param write: writes the content to the path (a ``str``) or file-like object it is given
    :param suffix: the suffix a name without one gets (``"zip"``, ``"pkl"``; ``None``: none)
    :param what: what is saved, for error messages (``"the model"``)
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
    _remove_stale_temp_files(target)
    tmp = pathlib.Path(f"{target}.tmp-{socket.gethostname()}-{os.getpid()}")
    try:
        # created here (the umask applies, as for a plain open), so that an unwritable folder is reported by name
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666))
    except OSError as error:
        raise _explained(error, target, what) from error
    try:
        write(os.fspath(tmp))
        _fsync_path(tmp)
        os.replace(tmp, target)
    except OSError as error:
        raise _explained(error, target, what) from error
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
    _fsync_path(target.parent, directory=True)
    return target
