"""Tiny environments with spaces the algorithms must reject (or accept once configured), one far from the origin with
unbounded or Dict observations, and a wrapper that poisons an environment with a non-finite value, shared by the
tests."""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class DiscreteActions(gym.Env):
    observation_space = spaces.Box(0.0, 1.0, (2,))
    action_space = spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


class ImageObs(DiscreteActions):
    observation_space = spaces.Box(0.0, 1.0, (2, 2))
    action_space = spaces.Box(-1.0, 1.0, (1,))


class Unbounded(DiscreteActions):
    observation_space = spaces.Box(-np.inf, np.inf, (2,))
    action_space = spaces.Box(-1.0, 1.0, (1,))


class Poisoned(gym.Wrapper):
    """``env`` with ``value`` as the reward (``what="reward"``) or as every entry of the observation at the ``at``-th
    step of its life."""

    def __init__(self, env: gym.Env, what: str, value: float = float("nan"), at: int = 20) -> None:
        super().__init__(env)
        self.what, self.value, self.at, self.steps = what, value, at, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.steps == self.at:
            if self.what == "reward":
                reward = self.value
            else:
                obs = np.full_like(obs, self.value)
        return obs, reward, terminated, truncated, info


class DriftEnv(gym.Env):
    """A point that drifts with the action in ``dim`` dimensions, far from the origin, under the declared bounds."""

    def __init__(self, dim: int = 6, bound: float = np.inf, dict_obs: bool = False) -> None:
        box = spaces.Box(-bound, bound, (dim,), dtype=np.float32)
        self.observation_space = spaces.Dict({"a": spaces.Box(-bound, bound, (2,)), "b": box}) if dict_obs else box
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.dim, self.dict_obs = dim, dict_obs

    def _obs(self):
        x = self.state.astype(np.float32)
        return {"a": x[:2].copy(), "b": x} if self.dict_obs else x

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.state = 1000.0 + self.np_random.normal(size=self.dim) * 50.0
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.state[:2] += 10.0 * np.asarray(action, dtype=np.float64)
        self.t += 1
        reward = float(-np.abs(self.state[:2] - 1000.0).sum() / 100.0)
        return self._obs(), reward, False, self.t >= 20, {}
