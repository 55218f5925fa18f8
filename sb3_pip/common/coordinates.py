"""
The coordinates PIP and CACLA work in: the environment's own observations, whatever wrappers the user stacks.

- **VecNormalize** is inverted. The replay buffer holds the environment's own observations (SB3 stores
  ``get_original_obs()``), so the learned dynamics model, the critic and the planner all work in those: the policy maps
  each normalised observation it is given back through the normaliser's statistics
  (:class:`ObservationUnnormalizer`), and the critic's minibatches are sampled without normalising their observations
  (:class:`RewardsOnly`; their rewards are normalised as SB3 normalises them). The environment's hints (RBF grid, angle
  pairs, the perfect model) then stay true under VecNormalize.
- **Wrappers that change observations** in another way (frame stacks, rescaling, a time feature ...) are named by
  :func:`observation_changes`: through them the environment's hints are dropped with a warning (:func:`env_hint`), and
  the perfect model, which maps the environment's own observations, is refused (:func:`check_perfect_model_coordinates`).
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize
from torch import nn

from sb3_pip.common.finite_guard import VecFiniteGuard
from sb3_pip.common.flatten import VecFlattenObservation

__all__ = [
    "ObservationUnnormalizer",
    "RewardsOnly",
    "action_changes",
    "check_normalizer_position",
    "check_perfect_model_coordinates",
    "env_hint",
    "observation_changes",
]


#: the Gymnasium wrapper class that transforms each ``kind`` of :func:`_changes`
_WRAPPER_CLASSES: dict[str, type[gym.Wrapper]] = {"observation": gym.ObservationWrapper, "action": gym.ActionWrapper}


def _vec_wrapper_changes(wrapper: VecEnvWrapper, kind: str) -> bool:
    """Whether a VecEnv wrapper changes the ``kind`` (``"observation"`` or ``"action"``) it passes on: its space differs
    from the one it wraps, unless it is one of sb3-pip's own, which keep the environment's coordinates (the non-finite
    guard leaves observations untouched, the flattening of ``Dict`` observations concatenates their entries)."""
    if isinstance(wrapper, (VecFiniteGuard, VecFlattenObservation)):
        return False
    return getattr(wrapper, f"{kind}_space") != getattr(wrapper.venv, f"{kind}_space")


def _gym_changes(env: gym.Env, kind: str) -> list[str]:
    """The wrappers of a Gymnasium env that change its ``kind`` (``"observation"`` or ``"action"``) from the
    unwrapped env's: a ``gymnasium.ObservationWrapper`` (an ``ActionWrapper``), unless it is the identity
    (``FlattenObservation`` of a flat ``Box``), or any wrapper whose space differs from the one it wraps."""
    wrapper_class = _WRAPPER_CLASSES[kind]
    attribute = f"{kind}_space"
    names = []
    while isinstance(env, gym.Wrapper):
        inner = env.env
        same = getattr(env, attribute) == getattr(inner, attribute)
        identity = same and isinstance(env, gym.wrappers.FlattenObservation)
        if (isinstance(env, wrapper_class) and not identity) or not same:
            names.append(type(env).__name__)
        env = inner
    return names


def _changes(env: VecEnv | None, kind: str) -> list[str]:
    if env is None:
        return []
    names = []
    normalizers = 0
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecNormalize) and kind == "observation" and env.norm_obs:
            normalizers += 1
            if normalizers > 1:  # only the outermost is inverted (the one SB3's algorithms find)
                names.append("VecNormalize (an inner one)")
        elif _vec_wrapper_changes(env, kind):
            names.append(type(env).__name__)
        env = env.venv
    envs = getattr(env, "envs", None)
    if envs:  # DummyVecEnv: its first env's wrappers, one by one
        return names + _gym_changes(envs[0], kind)
    # another VecEnv (SubprocVecEnv ...): its envs' wrappers can only be asked whether they are of a class
    wrapper_class = _WRAPPER_CLASSES[kind]
    if env.env_is_wrapped(wrapper_class, indices=[0])[0]:
        names.append(f"a gymnasium.{wrapper_class.__name__} inside {type(env).__name__}")
    return names


def observation_changes(env: VecEnv | None) -> list[str]:
    """
    The wrappers between an environment and the policy that change its observations, outermost first: any
    ``gymnasium.ObservationWrapper`` but the identity, and any wrapper (Gymnasium or VecEnv) whose observation space
    differs from the one it wraps. The outermost ``VecNormalize`` is not one of them (PIP and CACLA invert it), nor are
    sb3-pip's own wrappers. ``[]``: the policy sees the environment's own observations.

    :param env: the VecEnv the algorithm trains on (``None``: no environment, no wrappers)
    """
    return _changes(env, "observation")


def action_changes(env: VecEnv | None) -> list[str]:
    """The wrappers between an environment and the policy that change its actions (as :func:`observation_changes`
    does for observations, with ``gymnasium.ActionWrapper``).

    :param env: the VecEnv the algorithm trains on
    """
    return _changes(env, "action")


def check_normalizer_position(env: VecEnv | None, algorithm: str) -> None:
    """
    A ``ValueError`` where the observation normalisation of a ``VecNormalize`` cannot be inverted: another wrapper that
    changes observations lies outside it (the policy would see that wrapper's observations, not the normaliser's), or
    the observations are a ``Dict`` (sb3-pip flattens them outside the normaliser).

    :param env: the VecEnv the algorithm trains on
    :param algorithm: the algorithm's name, for the message
    """
    if env is None:
        return
    outside: list[str] = []
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecNormalize):
            if isinstance(env.observation_space, spaces.Dict):
                raise ValueError(
                    f"{algorithm} flattens Dict observations outside VecNormalize, which cannot then give the "
                    "environment's own observations back: wrap each env in gymnasium.wrappers.FlattenObservation "
                    "before VecNormalize."
                )
            if env.norm_obs and outside:
                raise ValueError(
                    f"{algorithm} works in the environment's own observations and inverts VecNormalize's "
                    f"normalisation, but {', '.join(outside)} outside VecNormalize changes the observations it would "
                    "invert: put VecNormalize outermost (e.g. VecNormalize(VecFrameStack(venv, n)))."
                )
            return
        if _vec_wrapper_changes(env, "observation"):
            outside.append(type(env).__name__)
        env = env.venv


def env_hint(env: VecEnv | None, name: str, what: str) -> Any:
    """
    The environment's attribute ``name`` (a hint about its own observations: RBF grid, angle pairs), or ``None`` when
    it has none, or, with a ``UserWarning`` saying why, when a wrapper changes the observations the policy sees
    (:func:`observation_changes`): a hint about the environment's observations would be wrong about those.

    :param env: the VecEnv the algorithm trains on
    :param name: the attribute
    :param what: what the hint fills in and how to set it by hand, for the warning
    """
    if env is None or not env.has_attr(name):
        return None
    changes = observation_changes(env)
    if changes:
        warnings.warn(
            f"The environment's {name} ({what}) is about its own observations, but {', '.join(changes)} changes the "
            "observations the policy sees, so it is not used: set it yourself for the wrapped observations if they "
            "need it.",
            UserWarning,
            stacklevel=3,
        )
        return None
    return env.get_attr(name, indices=[0])[0]


def check_perfect_model_coordinates(env: VecEnv | None) -> None:
    """
    A ``ValueError`` where the environment's own ``transition`` (``dynamics_model="perfect"``) would be given other
    coordinates than its own: a wrapper that changes the observations or the actions (:func:`observation_changes`,
    :func:`action_changes`).

    :param env: the VecEnv the algorithm trains on
    """
    for kind, changes in (("observations", observation_changes(env)), ("actions", action_changes(env))):
        if changes:
            raise ValueError(
                f'dynamics_model="perfect" is the environment\'s own transition, which maps its own {kind}, but '
                f'{", ".join(changes)} changes the {kind} PIP sees: use dynamics_model="learned" (fitted on the '
                "wrapped observations), pass your own transition for the wrapped coordinates as a torch.nn.Module, "
                "or remove the wrapper."
            )


class ObservationUnnormalizer(nn.Module):
    """
    The inverse of a ``VecNormalize``'s observation normalisation, ``obs * sqrt(var + epsilon) + mean``, with the
    statistics of the normaliser it was last synced with (:meth:`sync`; the identity until then, or without one).
    Its statistics are saved with the policy, so a loaded model without an environment inverts the normalisation it
    was trained with. Observations the normaliser clipped (beyond ``clip_obs`` standard deviations) come back at the
    clip.

    :param obs_dim: observation dimensions
    """

    def __init__(self, obs_dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", th.zeros(obs_dim))
        self.register_buffer("std", th.ones(obs_dim))
        #: whether a normaliser's statistics are in use
        self.active = False

    def sync(self, normalizer: VecNormalize | None) -> None:
        """Take the statistics of ``normalizer`` (``None``, or one that does not normalise observations: the
        identity)."""
        if normalizer is None or not normalizer.norm_obs:
            self.active = False
            return
        rms = normalizer.obs_rms
        self.mean.copy_(th.as_tensor(np.asarray(rms.mean), dtype=self.mean.dtype))
        self.std.copy_(th.as_tensor(np.sqrt(np.asarray(rms.var) + normalizer.epsilon), dtype=self.std.dtype))
        self.active = True

    def forward(self, obs: th.Tensor) -> th.Tensor:
        if not self.active:
            return obs
        return obs * self.std.to(obs.dtype) + self.mean.to(obs.dtype)

    def get_extra_state(self) -> dict[str, Any]:
        return {"active": self.active}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.active = bool(state["active"])

    def _load_from_state_dict(self, state_dict: Any, prefix: str, *args: Any) -> None:
        # a policy saved before observations were unnormalised has none of these entries: it stays the identity
        if not any(key.startswith(prefix) for key in state_dict):
            self.active = False
            return
        super()._load_from_state_dict(state_dict, prefix, *args)


class RewardsOnly:
    """
    A ``VecNormalize`` as SB3's replay buffers use it when they sample (``replay_buffer.sample(n, env=...)``), that
    normalises the rewards only: the observations stay the environment's own.

    :param normalizer: the algorithm's ``VecNormalize``
    """

    def __init__(self, normalizer: VecNormalize) -> None:
        self.normalizer = normalizer

    @staticmethod
    def normalize_obs(obs: Any) -> Any:
        return obs

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        return self.normalizer.normalize_reward(reward)
