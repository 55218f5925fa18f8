"""The dynamics models by name (``PIP(dynamics_model="learned" | "ensemble" | "perfect")``), model files, and the one
function that turns PIP's ``dynamics_model`` argument into a module."""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from torch import nn

from sb3_pip.common.dynamics.base import check_dynamics_module
from sb3_pip.common.dynamics.delta import DeltaDynamics
from sb3_pip.common.dynamics.ensemble import EnsembleDynamics
from sb3_pip.common.dynamics.mlp import LearnedDynamics
from sb3_pip.common.dynamics.model_file import read_dynamics_file
from sb3_pip.common.dynamics.perfect import PerfectDynamics, get_env_transition

#: the learned models by name: fitted on the random-exploration data, written to and read from model files
LEARNED_DYNAMICS_CLASSES: dict[str, type[DeltaDynamics]] = {"learned": LearnedDynamics, "ensemble": EnsembleDynamics}
#: names of the learned models
LEARNED_DYNAMICS = tuple(LEARNED_DYNAMICS_CLASSES)
#: every name PIP builds a model from (besides a file path or a module); "perfect" is built from the environment
DYNAMICS_CHOICES = (*LEARNED_DYNAMICS, "perfect")


def get_dynamics_class(kind: str) -> type[DeltaDynamics]:
    """The learned-model class named ``kind`` (one of ``LEARNED_DYNAMICS``)."""
    if kind not in LEARNED_DYNAMICS_CLASSES:
        raise ValueError(f"Unknown learned dynamics model {kind!r}: expected one of {LEARNED_DYNAMICS}.")
    return LEARNED_DYNAMICS_CLASSES[kind]


def load_dynamics(path: str | os.PathLike, device: th.device | str = "cpu", allow_pickle: bool = False) -> DeltaDynamics:
    """
    Load a learned model of any kind (single MLP or ensemble) written by :meth:`DeltaDynamics.save`. The file is read
    with ``torch.load(weights_only=True)``: loading it cannot run code.

    :param path: the file
    :param device: where the model goes
    :param allow_pickle: also read a file of the pickled format of earlier releases, which runs any code the file
        names (with a warning): only for files you trust; :func:`~sb3_pip.common.dynamics.convert_dynamics_file`
        rewrites such a file once
    :return: the model
    :raises ValueError: for a file that is not a dynamics file (naming it and what it should hold), and for a
        pickled file without ``allow_pickle``
    """
    data = read_dynamics_file(path, device, allow_pickle)
    if data["kind"] not in LEARNED_DYNAMICS_CLASSES:
        raise ValueError(
            f"{os.fspath(path)!r} holds a dynamics model of kind {data['kind']!r}, not one of {LEARNED_DYNAMICS}."
        )
    return get_dynamics_class(data["kind"]).from_file_data(data, device, path)


def make_dynamics(
    dynamics_model: str | nn.Module,
    observation_space: spaces.Box,
    action_space: spaces.Box,
    dynamics_kwargs: dict[str, Any] | None = None,
    env: Any = None,
) -> nn.Module:
    """
    The dynamics model that PIP's ``dynamics_model`` argument names.

    :param dynamics_model: a name of ``DYNAMICS_CHOICES``, the path of a file written by :meth:`DeltaDynamics.save`
        or a module (checked with :func:`~sb3_pip.common.dynamics.check_dynamics_module`)
    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param dynamics_kwargs: keyword arguments of a learned model's class
    :param env: the environment (a VecEnv or a Gymnasium env) whose ``transition`` is the perfect model
    :return: the module
    :raises ValueError: naming the argument and what it may be
    """
    if isinstance(dynamics_model, nn.Module):
        check_dynamics_module(dynamics_model, observation_space, action_space)
        return dynamics_model
    if not isinstance(dynamics_model, str):
        raise ValueError(
            f"dynamics_model must be one of {DYNAMICS_CHOICES}, a file path or a torch.nn.Module, "
            f"got {type(dynamics_model).__name__}."
        )
    if dynamics_model in LEARNED_DYNAMICS_CLASSES:
        model_class = get_dynamics_class(dynamics_model)
        try:
            return model_class(observation_space, action_space, **(dynamics_kwargs or {}))
        except TypeError as error:
            raise ValueError(
                f"dynamics_kwargs={dynamics_kwargs} do not fit dynamics_model={dynamics_model!r} "
                f"({model_class.__name__}): {error}. Pass only that class's keyword arguments."
            ) from error
    if dynamics_model == "perfect":
        if env is None:
            raise ValueError('dynamics_model="perfect" needs the environment: pass env= to PIP.load().')
        return PerfectDynamics(get_env_transition(env))
    if not os.path.isfile(dynamics_model):
        raise ValueError(
            f"dynamics_model={dynamics_model!r} is neither one of {DYNAMICS_CHOICES} nor an existing file: pass one of "
            "those names, a path written by PIP.save_dynamics(), or a torch.nn.Module."
        )
    model = load_dynamics(dynamics_model, device="cpu")
    for kind, own, given in (
        ("observation", model.observation_space, observation_space),
        ("action", model.action_space, action_space),
    ):
        if not same_box(own, given):
            raise ValueError(
                f"The dynamics model in {dynamics_model!r} was fitted for the {kind} space {describe_box(own)}, but this "
                f"environment's {kind} space is {describe_box(given)}: a learned model predicts in the coordinates it "
                "was fitted in (and keeps its predictions inside its own bounds), so it does not carry over. Fit a "
                "model on this environment, or pass the file of one fitted on the same spaces (and wrappers)."
            )
    return model


def same_box(a: spaces.Box, b: spaces.Box) -> bool:
    """Whether two ``Box`` spaces have the same shape and bounds (infinite bounds equal where both are infinite)."""
    if a.shape != b.shape:
        return False
    return bool(
        np.array_equal(np.asarray(a.low, np.float64), np.asarray(b.low, np.float64))
        and np.array_equal(np.asarray(a.high, np.float64), np.asarray(b.high, np.float64))
    )


def describe_box(space: spaces.Box) -> str:
    """A ``Box`` with its shape and bounds, shortened when they are long."""
    with np.printoptions(precision=4, threshold=8):
        return f"Box(low={np.asarray(space.low)}, high={np.asarray(space.high)}, shape={space.shape})"
