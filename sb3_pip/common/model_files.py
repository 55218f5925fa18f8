"""
The files of PIP and CACLA: SB3's ``save``, ``load``, ``save_replay_buffer`` and ``load_replay_buffer``, written whole
or not at all, and read with errors that name the file and what it holds.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import pickle
import zipfile
from collections.abc import Iterable
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv

from sb3_pip.utils.files import is_path, write_atomically

__all__ = ["ModelFiles", "saved_policy_module"]

SelfModelFiles = TypeVar("SelfModelFiles", bound="ModelFiles")


def saved_policy_module(path: str | os.PathLike | io.BufferedIOBase) -> str | None:
    """
    The module of the policy class an SB3 model zip was saved with (``"stable_baselines3.sac.policies"``), read from
    the zip's JSON ``data`` without unpickling anything; ``None`` where it cannot be told (not a zip, no such entry).

    :param path: the file (SB3's rule: the path, else the path with ``".zip"``) or a seekable file-like object
    """
    try:
        if is_path(path):
            file = pathlib.Path(path)  # type: ignore[arg-type]
            if not file.is_file() and pathlib.Path(f"{file}.zip").is_file():
                file = pathlib.Path(f"{file}.zip")
            with zipfile.ZipFile(file) as archive:
                data = json.loads(archive.read("data"))
        else:
            position = path.tell()  # type: ignore[union-attr]
            try:
                with zipfile.ZipFile(path) as archive:  # type: ignore[arg-type]
                    data = json.loads(archive.read("data"))
            finally:
                path.seek(position)  # type: ignore[union-attr]
        module = data["policy_class"]["__module__"]
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile, AttributeError):
        return None
    return module if isinstance(module, str) else None


class ModelFiles(OffPolicyAlgorithm):
    """SB3's file methods of an off-policy algorithm, each overriding SB3's documented one and calling it: saves
    through a temporary file renamed over the target, loads that name a wrong file. Base of
    :class:`~sb3_pip.common.off_policy.ValueCriticAlgorithm`."""

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfModelFiles],
        path: str | os.PathLike | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfModelFiles:
        """SB3's ``load``, after a look at the zip's ``data`` (JSON, nothing unpickled): a file saved by another
        algorithm (SAC, TD3, CACLA into ``PIP.load`` ...) raises a ``ValueError`` saying which one it is."""
        module = saved_policy_module(path)
        own = cls.policy_aliases["MlpPolicy"].__module__
        if module is not None and module != own and module.split(".")[0] in ("stable_baselines3", "sb3_contrib", "sb3_pip"):
            part = module.split(".")[1] if "." in module else ""
            algorithm = "A2C or PPO" if part == "common" else part.upper()
            name = os.fspath(path) if is_path(path) else "The file"
            raise ValueError(
                f"{name!r} holds a model of another algorithm ({algorithm}: its policy class comes from {module}), not a "
                f"{cls.__name__} model: load it with that algorithm's load()."
            )
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def save(
        self,
        path: str | os.PathLike | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save`` (``".zip"`` added to a name without a suffix, a file-like object written as it is), written
        whole or not at all: through a temporary file renamed over ``path``
        (:func:`~sb3_pip.utils.files.write_atomically`), so a kill during the save leaves the previous file."""
        base_save = super().save
        write_atomically(path, lambda target: base_save(target, exclude, include), suffix="zip", what="the model")

    def save_replay_buffer(self, path: str | os.PathLike | io.BufferedIOBase) -> None:
        """SB3's ``save_replay_buffer`` (``".pkl"`` added to a name without a suffix), written whole or not at all,
        as :meth:`save`."""
        base_save = super().save_replay_buffer
        write_atomically(path, base_save, suffix="pkl", what="the replay buffer")

    def load_replay_buffer(self, path: str | os.PathLike | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """SB3's ``load_replay_buffer``; a file that is truncated, not a pickle or holds no replay buffer raises a
        ``ValueError`` naming it (and the model keeps the buffer it had)."""
        previous = self.replay_buffer
        name = os.fspath(path) if is_path(path) else repr(path)
        try:
            super().load_replay_buffer(path, truncate_last_traj)  # type: ignore[arg-type]
        except (EOFError, pickle.UnpicklingError) as error:
            self.replay_buffer = previous
            raise ValueError(
                f"Cannot load the replay buffer {name}: the file is truncated or not a pickle ({type(error).__name__}: "
                f"{error}). A process killed while writing it leaves such a file: load a complete copy (e.g. the "
                "replay buffer of a checkpoint) or go on without it."
            ) from error
        except AssertionError as error:
            if isinstance(self.replay_buffer, ReplayBuffer):
                raise
            found = type(self.replay_buffer).__name__
            self.replay_buffer = previous
            raise ValueError(
                f"{name} holds a {found}, not a replay buffer: pass a file written by save_replay_buffer()."
            ) from error
