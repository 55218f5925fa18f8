"""Dict observations (e.g. DeepMind Control through shimmy) flattened into one 1-D Box, as PIP and CACLA need."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn


def _check_dict_of_boxes(space: spaces.Dict) -> None:
    bad = {key: type(sub).__name__ for key, sub in space.spaces.items() if not isinstance(sub, spaces.Box)}
    if bad:
        raise ValueError(
            f"PIP and CACLA flatten Dict observations of Box entries only; {bad} are not Boxes: wrap the environment so "
            "that every entry is a Box (or the observation one 1-D Box)."
        )


def flat_box(space: spaces.Dict) -> spaces.Box:
    """The float32 1-D ``Box`` of a ``Dict`` of ``Box`` entries, entries concatenated in the Dict's key order."""
    _check_dict_of_boxes(space)
    lows = [np.asarray(sub.low, dtype=np.float64).reshape(-1) for sub in space.spaces.values()]
    highs = [np.asarray(sub.high, dtype=np.float64).reshape(-1) for sub in space.spaces.values()]
    low, high = np.concatenate(lows), np.concatenate(highs)
    # bounds beyond float32 become infinite rather than overflowing silently
    with np.errstate(over="ignore"):
        return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


def flatten_dict_observation(space: spaces.Dict, observation: dict[str, Any]) -> np.ndarray:
    """
    A ``Dict`` observation (one, or a batch whose entries have a leading batch dimension) as the float32 vector(s)
    :class:`VecFlattenObservation` makes of it: ``(dim,)`` for one, ``(n, dim)`` for a batch.

    :param space: the ``Dict`` observation space of ``Box`` entries the model was trained on
    :param observation: the observation, a dict with the space's keys
    :raises ValueError: for keys that are not the space's, or entries of the wrong shape
    """
    if set(observation) != set(space.spaces):
        raise ValueError(
            f"The observation's keys {sorted(observation)} are not those of the Dict space the model was trained on, "
            f"{sorted(space.spaces)}: pass the observation of that environment."
        )
    entries = {key: np.asarray(observation[key], dtype=np.float32) for key in space.spaces}
    first_key = next(iter(space.spaces))
    first = entries[first_key]
    batched = first.shape != space.spaces[first_key].shape
    lead = first.shape[:1] if batched else ()
    for key, sub in space.spaces.items():
        if entries[key].shape != (*lead, *sub.shape):  # type: ignore[misc]
            raise ValueError(
                f"Observation entry {key!r} has shape {entries[key].shape}, expected {sub.shape} (one observation) or "
                f"(n, *{sub.shape}) (a batch, as for {first_key!r})."
            )
    return np.concatenate([entries[key].reshape(*lead, -1) for key in space.spaces], axis=-1)


class VecFlattenObservation(VecEnvWrapper):
    """
    A VecEnv wrapper that turns ``Dict`` observations of ``Box`` entries into one float32 vector per env: each entry
    flattened, concatenated in the Dict's key order (as ``gymnasium.spaces.flatten``), also for the
    ``terminal_observation`` of finished episodes.

    :param venv: a VecEnv with a ``Dict`` observation space of ``Box`` entries
    """

    def __init__(self, venv: VecEnv) -> None:
        if not isinstance(venv.observation_space, spaces.Dict):
            raise ValueError(f"VecFlattenObservation needs a Dict observation space, got {venv.observation_space}.")
        self.dict_space = venv.observation_space
        super().__init__(venv, observation_space=flat_box(self.dict_space))

    def flatten(self, obs: dict[str, np.ndarray], batched: bool = True) -> np.ndarray:
        """``obs`` (a dict of ``(n_envs, *shape)`` arrays, or of ``shape`` arrays with ``batched=False``) as one array."""
        lead = (self.num_envs,) if batched else ()
        parts = [np.asarray(obs[key], dtype=np.float32).reshape(*lead, -1) for key in self.dict_space.spaces]
        return np.concatenate(parts, axis=-1)

    def reset(self) -> VecEnvObs:
        return self.flatten(self.venv.reset())  # type: ignore[arg-type]

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            terminal = info.get("terminal_observation")
            if isinstance(terminal, dict):
                info["terminal_observation"] = self.flatten(terminal, batched=False)
        return self.flatten(obs), rewards, dones, infos  # type: ignore[arg-type]


def flatten_dict_observations(env: Any) -> Any:
    """``env`` (a VecEnv) with ``Dict`` observations flattened by :class:`VecFlattenObservation`; other envs as they are."""
    if isinstance(env, VecEnv) and isinstance(env.observation_space, spaces.Dict):
        return VecFlattenObservation(env)
    return env
