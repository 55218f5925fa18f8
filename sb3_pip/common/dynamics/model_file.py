"""
The file of a learned dynamics model (``PIP.save_dynamics``, :func:`~sb3_pip.common.dynamics.load_dynamics`): plain
data and tensors only, read with ``torch.load(weights_only=True)``, so loading a file cannot run code.

The file is a dict: ``format`` (``"sb3_pip.dynamics"``), ``version``, ``kind`` (``"learned"``, ``"ensemble"``),
``kwargs`` (the constructor arguments: each space as its ``low`` / ``high`` tensors, ``shape`` and ``dtype`` name, the
activation as the name of a ``torch.nn`` activation of :data:`ACTIVATIONS`) and ``state_dict``. Files written by
sb3-pip before this format held pickled spaces and classes, which only an unpickler that runs code can read: they
are refused with a message saying how to convert them (:func:`convert_dynamics_file`, after which they load as any
other).
"""

from __future__ import annotations

import io
import os
import pickle
import re
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_pip.utils.files import write_atomically

__all__ = ["ACTIVATIONS", "FILE_FORMAT", "FILE_VERSION", "convert_dynamics_file", "read_dynamics_file", "write_dynamics_file"]

#: the ``format`` entry of a dynamics file
FILE_FORMAT = "sb3_pip.dynamics"
#: the version of the format written (1: the pickled files of earlier releases, which have no ``format`` entry)
FILE_VERSION = 2
#: activations a dynamics file may name (classes of ``torch.nn`` without constructor arguments to save)
ACTIVATIONS = (
    "CELU", "ELU", "GELU", "Hardsigmoid", "Hardswish", "Hardtanh", "Identity", "LeakyReLU", "LogSigmoid", "Mish",
    "ReLU", "ReLU6", "SELU", "SiLU", "Sigmoid", "Softplus", "Softsign", "Tanh", "Tanhshrink",
)  # fmt: skip
_PLAIN = (type(None), bool, int, float, str)


def _name(path: Any) -> str:
    return repr(os.fspath(path)) if isinstance(path, (str, os.PathLike)) else repr(path)


# --- encoding --------------------------------------------------------------------------------------------------------


def encode_space(space: spaces.Box) -> dict[str, Any]:
    """A ``Box`` as plain data: ``low`` and ``high`` tensors, ``shape`` and the ``dtype`` name."""
    return {
        "low": th.as_tensor(np.array(space.low, copy=True)),
        "high": th.as_tensor(np.array(space.high, copy=True)),
        "shape": [int(n) for n in space.shape],
        "dtype": np.dtype(space.dtype).name,
    }


def decode_space(data: Any, what: str) -> spaces.Box:
    """The ``Box`` of :func:`encode_space` (``ValueError`` naming ``what`` if ``data`` is not one)."""
    if isinstance(data, spaces.Box):  # a converted file's pickled space
        return data
    try:
        shape = tuple(int(n) for n in data["shape"])
        dtype = np.dtype(str(data["dtype"]))
        low, high = (np.asarray(data[key].cpu().numpy(), dtype=dtype).reshape(shape) for key in ("low", "high"))
        return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError, AttributeError) as error:
        raise ValueError(f"{what} is not a Box space of a dynamics file ({type(error).__name__}: {error}).") from error


def encode_activation(activation_fn: Any) -> str:
    """The name of an activation class of :data:`ACTIVATIONS` (``ValueError`` for another class)."""
    name = getattr(activation_fn, "__name__", None)
    if name not in ACTIVATIONS or getattr(nn, name) is not activation_fn:
        raise ValueError(
            f"activation_fn={activation_fn!r} cannot be written to a dynamics file, which names one of the torch.nn "
            f"activations {ACTIVATIONS}: use one of them, or save the whole model with model.save()."
        )
    return name


def decode_activation(name: Any) -> type[nn.Module]:
    """The ``torch.nn`` activation class named ``name`` (one of :data:`ACTIVATIONS`)."""
    if isinstance(name, type) and issubclass(name, nn.Module):  # a converted file's pickled class
        return name
    if name not in ACTIVATIONS:
        raise ValueError(f"activation_fn={name!r} is not one of the activations a dynamics file may name: {ACTIVATIONS}.")
    return getattr(nn, name)


def _check_plain(value: Any, key: str) -> None:
    if isinstance(value, (list, tuple)):
        for item in value:
            _check_plain(item, key)
    elif not isinstance(value, (*_PLAIN, th.Tensor)):
        raise ValueError(
            f"The dynamics model's constructor argument {key}={value!r} is not plain data (numbers, strings, lists), "
            "so it cannot be written to a dynamics file: save the whole model with model.save()."
        )


def encode_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Constructor arguments as plain data: spaces by :func:`encode_space`, ``activation_fn`` by name."""
    encoded: dict[str, Any] = {}
    for key, value in kwargs.items():
        if isinstance(value, spaces.Box):
            value = encode_space(value)
        elif key == "activation_fn":
            value = encode_activation(value)
        else:
            _check_plain(value, key)
        encoded[key] = value
    return encoded


def decode_kwargs(kwargs: Any, path: Any) -> dict[str, Any]:
    """The constructor arguments of :func:`encode_kwargs`."""
    if not isinstance(kwargs, Mapping):
        raise ValueError(f"{_name(path)} has no constructor arguments (`kwargs`) of a dynamics model.")
    decoded = dict(kwargs)
    for key in ("observation_space", "action_space"):
        if key not in decoded:
            raise ValueError(f"{_name(path)} lacks the model's {key}: it is not a file written by PIP.save_dynamics().")
        decoded[key] = decode_space(decoded[key], f"The {key} of {_name(path)}")
    if "activation_fn" in decoded:
        decoded["activation_fn"] = decode_activation(decoded["activation_fn"])
    return decoded


# --- the file --------------------------------------------------------------------------------------------------------


def write_dynamics_file(
    path: str | os.PathLike | io.IOBase, kind: str, kwargs: Mapping[str, Any], state_dict: Mapping
) -> None:
    """
    Write a dynamics file, whole or not at all (:func:`~sb3_pip.utils.files.write_atomically`).

    :param path: the file (no suffix is added) or a file-like object
    :param kind: the model's name (``"learned"``, ``"ensemble"``)
    :param kwargs: its constructor arguments
    :param state_dict: its weights and buffers
    :raises ValueError: for a constructor argument that is not plain data, a space or a listed activation
    :raises OSError: where the file cannot be written (a full disk: ``ENOSPC``), naming it
    """
    data = {"format": FILE_FORMAT, "version": FILE_VERSION, "kind": kind, "kwargs": encode_kwargs(kwargs)}
    data["state_dict"] = dict(state_dict)
    write_atomically(path, lambda file: th.save(data, file), what="the dynamics model", mode="wb")


def _not_a_dynamics_file(path: Any, reason: str) -> ValueError:
    return ValueError(
        f"{_name(path)} is not a dynamics model file written by PIP.save_dynamics() ({reason}): it should hold a dict "
        f"with format={FILE_FORMAT!r}, kind, kwargs and state_dict. A whole PIP model (.zip) loads with PIP.load()."
    )


def _legacy_message(path: Any, named: str) -> str:
    return (
        f"{_name(path)} is not in the weights-only dynamics file format: it is a pickle that names {named}, either a "
        "dynamics file written by an earlier sb3-pip (which pickled the spaces and classes) or a crafted file, and "
        "reading it would run the code its pickle names. If you trust the file (you wrote it), convert it once with "
        "sb3_pip.common.dynamics.convert_dynamics_file(path), or load it with load_dynamics(path, allow_pickle=True); "
        "either runs that code."
    )


def read_dynamics_file(
    path: str | os.PathLike | io.IOBase, device: th.device | str = "cpu", allow_pickle: bool = False
) -> dict[str, Any]:
    """
    The content of a dynamics file: ``{"kind", "kwargs", "state_dict"}``, with the spaces and the activation decoded.

    :param path: the file or a file-like object
    :param device: where the tensors go
    :param allow_pickle: read a file of the earlier pickled format (``torch.load(weights_only=False)``, with a
        warning: it runs the code the file names; load only files you trust)
    :return: the content
    :raises ValueError: for a file that is not a dynamics file, naming it and what it should hold, and for a pickled
        file without ``allow_pickle``
    """
    try:
        if allow_pickle:
            warnings.warn(
                f"Loading {_name(path)} with allow_pickle=True unpickles it, which runs any code the file names: "
                "load only files you trust.",
                UserWarning,
                stacklevel=3,
            )
            data = th.load(path, map_location=device, weights_only=False)
        else:
            data = th.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as error:
        named = re.search(r"GLOBAL ([\w.]+)", str(error))
        if not allow_pickle and named:  # a pickle naming a class or function: the earlier format, or a crafted file
            raise ValueError(_legacy_message(path, named[1])) from None
        reason = re.search(r"WeightsUnpickler error: \s*(.+)", str(error))
        raise _not_a_dynamics_file(path, reason[1].strip() if reason else str(error).splitlines()[0]) from None
    except (FileNotFoundError, IsADirectoryError, PermissionError):
        raise
    except Exception as error:  # torch's readers raise many kinds of errors on foreign bytes
        first_line = str(error).splitlines()[0] if str(error) else ""
        raise _not_a_dynamics_file(path, f"{type(error).__name__}: {first_line}") from error
    if not isinstance(data, Mapping):
        raise _not_a_dynamics_file(path, f"it holds a {type(data).__name__}")
    missing = [key for key in ("kwargs", "state_dict") if key not in data]
    if missing:
        raise _not_a_dynamics_file(path, f"it lacks {', '.join(missing)}; its keys are {sorted(map(str, data))}")
    if "format" in data and data["format"] != FILE_FORMAT:
        raise _not_a_dynamics_file(path, f"its format is {data['format']!r}")
    if int(data.get("version", 1)) > FILE_VERSION:
        raise ValueError(
            f"{_name(path)} is a dynamics file of format version {data['version']}, newer than this sb3-pip reads "
            f"({FILE_VERSION}): upgrade sb3-pip."
        )
    state_dict = data["state_dict"]
    if not isinstance(state_dict, Mapping) or not all(isinstance(v, th.Tensor) for v in state_dict.values()):
        raise _not_a_dynamics_file(path, "its state_dict is not a dict of tensors")
    kind = data.get("kind", "learned")  # files written before ensembles existed
    if not isinstance(kind, str):
        raise _not_a_dynamics_file(path, f"its kind is {kind!r}")
    return {"kind": kind, "kwargs": decode_kwargs(data["kwargs"], path), "state_dict": state_dict}


def convert_dynamics_file(path: str | os.PathLike, new_path: str | os.PathLike | None = None) -> None:
    """
    Rewrite a dynamics file of the earlier pickled format in the weights-only format. Reading it unpickles it, which
    runs any code it names (with a warning): convert only files you trust.

    :param path: the file to convert
    :param new_path: where to write the converted file (``None``: over ``path``, atomically)
    """
    data = read_dynamics_file(path, allow_pickle=True)
    write_dynamics_file(path if new_path is None else new_path, data["kind"], data["kwargs"], data["state_dict"])
