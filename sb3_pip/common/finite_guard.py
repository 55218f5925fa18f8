"""
The non-finite guard: a VecEnv wrapper that checks, at their source, the values an algorithm's replay buffer gets from
its environment, and a way to take one step back out of a replay buffer.

One NaN or infinite value in the replay buffer turns every weight of a critic (and of a dynamics model) into NaN. The
wrapper (:class:`VecFiniteGuard`) looks at each step's observations, actions, rewards and terminal observations as
they pass, and names the first non-finite one in the step's ``infos`` (:data:`NON_FINITE_KEY`); the algorithm decides
what a named step does (:class:`~sb3_pip.common.off_policy.ValueCriticAlgorithm` raises a ``ValueError``, or with
``skip_non_finite=True`` leaves the step out of its replay buffer with :func:`taken_back`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, is_vecenv_wrapped, unwrap_vec_normalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

__all__ = ["NON_FINITE_KEY", "VecFiniteGuard", "first_non_finite", "guard_finite", "non_finite_problem", "taken_back"]

#: the key of a step's ``infos`` (each env's) that names its first non-finite value, e.g.
#: ``"a non-finite reward (nan) from env 0"``; absent where every value of the step is finite
NON_FINITE_KEY = "non_finite"


def first_non_finite(candidates: list[tuple[str, Any]], n_envs: int) -> str | None:
    """
    The first NaN or infinite value of ``candidates`` (in their order), with its env, or ``None``.

    :param candidates: ``(name, value)`` pairs: a value is an ``(n_envs, ...)`` array (or a dict of them); a name
        starting with ``"terminal"`` is one env's terminal observation, named without an env index
    :param n_envs: the number of envs
    :return: e.g. ``"a non-finite next observation (nan) from env 1"``
    """
    for name, value in candidates:
        for key, array in value.items() if isinstance(value, dict) else [(None, value)]:
            array = np.asarray(array)
            if array.dtype.kind not in "fc" or np.all(np.isfinite(array)):
                continue
            label = name if key is None else f"{name} entry {key!r}"
            if name.startswith("terminal"):
                return f"a non-finite {label} ({array.ravel()[~np.isfinite(array.ravel())][0]})"
            rows = array.reshape(n_envs, -1) if array.size % n_envs == 0 else array.reshape(1, -1)
            env_index = int(np.flatnonzero(~np.isfinite(rows).all(axis=1))[0])
            bad = rows[env_index][~np.isfinite(rows[env_index])][0]
            return f"a non-finite {label} ({bad}) from env {env_index}"
    return None


def non_finite_problem(infos: list[dict[str, Any]]) -> str | None:
    """What :class:`VecFiniteGuard` found non-finite in the step of these ``infos``, or ``None``."""
    return infos[0].get(NON_FINITE_KEY) if infos else None


class VecFiniteGuard(VecEnvWrapper):
    """
    A VecEnv wrapper that checks every value of a step that a replay buffer stores: the observation the step starts
    from (the previous step's or the reset's), the next observation, the action, the reward and, for a finished
    episode, its terminal observation. The first NaN or infinite one is named in each env's ``infos`` of that step
    under :data:`NON_FINITE_KEY`; the values themselves pass unchanged.

    It belongs outside a ``VecNormalize``, so that it sees what the policy sees; where one is inside, it also checks
    the raw values (``get_original_obs()``, ``get_original_reward()``), which the replay buffer stores: the observation
    a step starts from is then checked raw.

    :param venv: the (SB3-wrapped) environment
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._normalize = unwrap_vec_normalize(venv)
        # what is non-finite in the observations of the last reset or step (the start of the next step), or None
        self._start_problem: str | None = None
        # what is non-finite in the actions of the step under way (checked before the envs see them), or None
        self._action_problem: str | None = None

    def _check_start(self, obs: VecEnvObs) -> None:
        start = self._normalize.get_original_obs() if self._normalize is not None else obs
        self._start_problem = first_non_finite([("observation", start)], self.num_envs)

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self._check_start(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._action_problem = first_non_finite([("action", actions)], self.num_envs)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        candidates: list[tuple[str, Any]] = [("reward", rewards)]
        if self._normalize is not None:
            candidates += [
                ("next observation", self._normalize.get_original_obs()),
                ("reward", self._normalize.get_original_reward()),
            ]
        for env_index, done in enumerate(dones):
            terminal = infos[env_index].get("terminal_observation") if done else None
            if terminal is not None:
                candidates.append((f"terminal observation of env {env_index}", terminal))
        problem = (
            self._start_problem
            or first_non_finite([("next observation", obs)], self.num_envs)
            or self._action_problem
            or first_non_finite(candidates, self.num_envs)
        )
        if problem is not None:
            for info in infos:
                info[NON_FINITE_KEY] = problem
        self._check_start(obs)
        return obs, rewards, dones, infos


def guard_finite(env: VecEnv) -> VecEnv:
    """``env`` wrapped in a :class:`VecFiniteGuard`, unless it has one."""
    return env if is_vecenv_wrapped(env, VecFiniteGuard) else VecFiniteGuard(env)


@contextmanager
def taken_back(replay_buffer: ReplayBuffer) -> Iterator[None]:
    """
    Undo the ``add`` of one step to ``replay_buffer`` inside the ``with`` block: its position, whether it is full and
    the rows the step wrote (its slot, and the next one, which the memory-efficient buffer writes the next observation
    to) are given back as they were.

    :param replay_buffer: a replay buffer whose arrays (observations, actions, rewards ..., or dicts of them) have
        ``buffer_size`` rows
    """
    size = replay_buffer.buffer_size
    slots = [replay_buffer.pos, (replay_buffer.pos + 1) % size]
    full = replay_buffer.full
    saved: list[tuple[np.ndarray, np.ndarray]] = []
    for value in vars(replay_buffer).values():
        for array in value.values() if isinstance(value, dict) else [value]:
            if isinstance(array, np.ndarray) and array.ndim > 0 and len(array) == size:
                saved.append((array, array[slots].copy()))
    try:
        yield
    finally:
        for array, rows in saved:
            array[slots] = rows
        replay_buffer.pos, replay_buffer.full = slots[0], full
