"""Tiny environments with spaces the algorithms must reject (or accept once configured), and a wrapper that poisons an
environment with a non-finite value, shared by the tests."""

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
