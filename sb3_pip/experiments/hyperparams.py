"""
rl-zoo-style YAML hyperparameters as the keyword arguments of an algorithm, without rl-zoo's experiment manager.

A configuration file holds one section per environment id (the bundled ``zoo_configs/*.yml`` and rl-zoo's own
``hyperparams/*.yml``). :func:`model_kwargs` turns a section into what the algorithm's constructor takes, the way
``rl_zoo3.train`` does for the keys those files use:

- ``n_timesteps`` is dropped (an experiment sets its own budget) and ``policy`` is returned apart;
- schedule strings (``learning_rate: lin_1e-3``) become a linear decay to 0 over the run (:func:`parse_schedule`);
- ``train_freq: [1, "episode"]`` becomes a tuple;
- ``policy_kwargs``, ``replay_buffer_class`` and ``replay_buffer_kwargs`` strings are evaluated as Python, with the
  names rl-zoo gives them and those of :data:`sb3_pip.zoo.ZOO_NAMES` (:func:`sb3_pip.zoo.evaluate_hyperparams`);
- ``noise_type`` (``normal`` or ``ornstein-uhlenbeck``) and ``noise_std`` become an ``action_noise``
  (:func:`make_action_noise`).

Keys that make rl-zoo wrap the environment (``normalize``, ``frame_stack``, ``env_wrapper`` ...) are refused: an
experiment that needs them runs through ``sb3-pip train`` instead.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: Keys of an rl-zoo section that are environment settings, not the algorithm's: not supported here.
ENV_KEYS = ("n_envs", "normalize", "normalize_kwargs", "frame_stack", "env_wrapper", "vec_env_wrapper", "callback")
#: Keys that may hold a schedule string.
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf", "delta_std")


def has_section(path: str | Path, env_id: str) -> bool:
    """
    Whether an rl-zoo configuration file has a section for ``env_id``.

    :param path: a YAML file with one mapping per environment id
    :param env_id: the section looked for
    """
    import yaml

    with open(path, encoding="utf-8") as file:
        return env_id in (yaml.safe_load(file) or {})


def read_section(path: str | Path, env_id: str) -> dict[str, Any]:
    """
    The section of ``env_id`` in an rl-zoo configuration file, as written.

    :param path: a YAML file with one mapping per environment id
    :param env_id: the section to read
    """
    import yaml

    with open(path, encoding="utf-8") as file:
        sections = yaml.safe_load(file) or {}
    if env_id not in sections:
        raise KeyError(f"{path} has no section for {env_id} (it has: {', '.join(map(str, sections)) or 'none'})")
    return dict(sections[env_id])


def parse_schedule(value: Any) -> Any:
    """
    A value of rl-zoo's schedule syntax: ``"lin_<x>"`` is a linear decay from ``x`` at the start to 0 at the end
    (SB3's ``LinearSchedule``, called with the remaining progress); a number stays a number.

    :param value: a number or ``"lin_<x>"``
    """
    if not isinstance(value, str):
        return value
    kind, _, initial = value.partition("_")
    if kind != "lin" or not initial:
        raise ValueError(f"unknown schedule {value!r}: use a number or 'lin_<initial value>', e.g. 'lin_1e-3'")
    from stable_baselines3.common.utils import LinearSchedule

    return LinearSchedule(start=float(initial), end=0.0, end_fraction=1.0)


def make_action_noise(noise_type: str, noise_std: float, n_actions: int) -> Any:
    """
    rl-zoo's ``noise_type``/``noise_std`` as an SB3 action noise: zero mean, standard deviation ``noise_std`` per action
    dimension (in SB3's scaled action units [-1, 1]).

    :param noise_type: ``"normal"`` (Gaussian) or ``"ornstein-uhlenbeck"``
    :param noise_std: the standard deviation
    :param n_actions: the action dimension
    """
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    classes = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
    kind = noise_type.strip()
    if kind not in classes:
        raise ValueError(f"unknown noise_type {noise_type!r}: use one of {', '.join(classes)}")
    return classes[kind](mean=np.zeros(n_actions), sigma=noise_std * np.ones(n_actions))


def model_kwargs(
    section: Mapping[str, Any],
    action_space: Any,
    hyperparams: Mapping[str, Any] | None = None,
    policy_kwargs: Mapping[str, Any] | None = None,
) -> tuple[str, dict[str, Any]]:
    """
    The policy and keyword arguments of an algorithm from an rl-zoo section (see the module's description).

    :param section: an environment's section of a configuration file (:func:`read_section`), or ``{}``
    :param action_space: the environment's action space (its dimension sizes the action noise)
    :param hyperparams: values that replace the section's, in the same syntax (e.g. ``{"learning_starts": 0}``)
    :param policy_kwargs: entries merged into the section's ``policy_kwargs`` (e.g. ``{"net_arch": [64, 64]}``), where a
        ``policy_kwargs`` in ``hyperparams`` replaces it whole
    :return: the policy (``"MlpPolicy"`` unless the section says otherwise) and the keyword arguments
    """
    from sb3_pip.zoo import evaluate_hyperparams

    kwargs = copy.deepcopy({**section, **(hyperparams or {})})  # the algorithm may change what it is given
    refused = [key for key in ENV_KEYS if key in kwargs]
    if refused:
        raise ValueError(f"{', '.join(refused)}: environment settings of rl-zoo, not supported here; use sb3-pip train")
    kwargs.pop("n_timesteps", None)
    policy = kwargs.pop("policy", "MlpPolicy")
    for key in SCHEDULE_KEYS:
        if key in kwargs:
            kwargs[key] = parse_schedule(kwargs[key])
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    kwargs = evaluate_hyperparams(kwargs)
    if policy_kwargs:
        kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}), **copy.deepcopy(policy_kwargs)}
    noise_type, noise_std = kwargs.pop("noise_type", None), kwargs.pop("noise_std", None)
    if noise_type is not None:
        kwargs["action_noise"] = make_action_noise(noise_type, noise_std, action_space.shape[0])
    return policy, kwargs
