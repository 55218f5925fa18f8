"""Image observations, refused with an error that says why and what works, until PIP plans from pixels.

PIP's critic, dynamics model and planner work on 1-D state vectors. An image observation (SB3's image space:
``Box(0, 255, (H, W, C), uint8)``, as ``CarRacing-v3`` gives) is refused before SB3 wraps the environment, so that the
error shows the shape the environment gives, not the one after SB3's channel-first transpose (``VecTransposeImage``),
and ``policy="CnnPolicy"`` gets the same error instead of SB3's ``Policy CnnPolicy unknown``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env

__all__ = ["image_observation_error", "is_image_space", "refuse_images"]

#: the policy name SB3's algorithms give image observations
CNN_POLICY = "CnnPolicy"


def is_image_space(space: spaces.Space) -> bool:
    """Whether ``space`` is an image as SB3 sees one: a 2-D or 3-D ``uint8`` ``Box`` of pixel values 0 to 255, in
    either channel order."""
    return (
        isinstance(space, spaces.Box)
        and space.dtype == np.uint8
        and len(space.shape) in (2, 3)
        and bool(np.all(space.low == 0))
        and bool(np.all(space.high == 255))
    )


def image_observation_error(name: str, space: spaces.Space | None = None, key: str | None = None) -> ValueError:
    """
    The error for an image observation ``space`` (the entry ``key`` of a ``Dict``), or for ``CnnPolicy`` when
    ``space`` is ``None``: that ``name`` does not work on pixels yet, the shape as given, and what works instead.

    :param name: the algorithm or policy, e.g. ``"PIP"``
    :param space: the image space, as the environment gives it
    :param key: the ``Dict`` entry holding the image, if any
    """
    if space is None:
        what = f"{name} has no {CNN_POLICY}: it does not work on pixels yet"
    else:
        where = f"the observation entry {key!r}" if key is not None else "the observation"
        shape = " x ".join(str(size) for size in space.shape)
        what = f"{name} does not work on pixels yet: {where} is an image, {space} ({shape})"
    return ValueError(
        f"{what}. {name} works on 1-D state vectors (MlpPolicy). What works: a state-based version of the task (a 1-D "
        "Box of positions and velocities, as the MuJoCo and DeepMind Control state observations are), or an encoder of "
        "your own that turns each frame into a vector of features: a gymnasium.ObservationWrapper around the "
        f"environment whose observation_space is a 1-D Box of those features, on which {name} then learns as on any "
        "state (PIP learns its dynamics model of them too). Flattening the pixels (FlattenObservation) is no way round: "
        "it gives a vector of raw pixels, not a state."
    )


def _image_entry(space: spaces.Space) -> tuple[bool, str | None]:
    """``(True, key)`` where ``space`` is an image (``key``: its ``Dict`` entry, else ``None``), else ``(False, None)``."""
    if is_image_space(space):
        return True, None
    if isinstance(space, spaces.Dict):
        for key, entry in space.spaces.items():
            if is_image_space(entry):
                return True, str(key)
    return False, None


def refuse_images(name: str, policy: Any, env: Any, verbose: int = 0) -> Any:
    """
    The environment an algorithm is built on, refused with :func:`image_observation_error` where its observations are
    images or the policy is ``"CnnPolicy"``. An environment id is made here, as SB3's ``maybe_make_env`` would make it
    a moment later (SB3 then uses the environment as it is), so that its space is seen before SB3's wrapping.

    :param name: the algorithm's name
    :param policy: the ``policy`` argument
    :param env: the ``env`` argument: an id, a ``gymnasium.Env``, a ``VecEnv`` or ``None`` (SB3's ``load()``)
    :param verbose: as in SB3 (``maybe_make_env`` says which environment it makes)
    :return: ``env``, made where it was an id
    """
    if CNN_POLICY in (policy, env):  # PIP("CnnPolicy", env) and the short form PIP("CnnPolicy")
        raise image_observation_error(name)
    if env is None:
        return env
    env = maybe_make_env(env, verbose)  # SB3's own: an id is made, anything else is returned as it is
    space = getattr(env, "observation_space", None)
    image, key = _image_entry(space) if space is not None else (False, None)
    if image:
        raise image_observation_error(name, space.spaces[key] if key is not None else space, key)
    return env
