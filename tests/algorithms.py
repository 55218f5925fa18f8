"""PIP and CACLA, built small for the cross-algorithm tests (test_run.py, test_save_load.py)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pip import CACLA, PIP, CACLAPolicy, PIPPolicy

GRID = "ContinuousGridWorld-v0"
PENDULUM = "Pendulum-v1"
ALGOS = (PIP, CACLA)
POLICIES: dict[type[BaseAlgorithm], type] = {PIP: PIPPolicy, CACLA: CACLAPolicy}

SMALL_NET = [32, 32]
FAST_PLANNER = dict(n_particles=10, n_iterations=2, plan_length=3, n_neighbors=5)
# Pendulum-v1 has no RBF grid of the paper: a coarse one keeps its networks small
PENDULUM_RBF = dict(n_centers=(3, 3, 5))


def _defaults(model_class: type[BaseAlgorithm], env_id: str) -> dict[str, Any]:
    """PIP: the grid world's perfect model (no random phase), Pendulum-v1's learned one after 100 random steps."""
    policy_kwargs: dict[str, Any] = {"net_arch": list(SMALL_NET)}
    if env_id == PENDULUM:
        policy_kwargs["features_extractor_kwargs"] = dict(PENDULUM_RBF)
    if model_class is PIP:
        policy_kwargs["planner_kwargs"] = dict(FAST_PLANNER)
        if env_id == GRID:
            return dict(dynamics_model="perfect", learning_starts=0, policy_kwargs=policy_kwargs)
        return dict(dynamics_model="learned", learning_starts=100, dynamics_kwargs=dict(epochs=2), policy_kwargs=policy_kwargs)
    return dict(learning_starts=30, batch_size=64, action_noise=0.01, policy_kwargs=policy_kwargs)


def quick_model(model_class: type[BaseAlgorithm], env_id: str = GRID, n_envs: int = 1, **kwargs: Any) -> Any:
    """
    ``model_class`` on ``env_id`` (``n_envs`` > 1: a ``DummyVecEnv``) with small networks and, for PIP, a small swarm;
    ``kwargs`` replace the defaults (``policy_kwargs`` entries are merged).
    """
    settings = _defaults(model_class, env_id)
    settings["policy_kwargs"].update(kwargs.pop("policy_kwargs", {}))
    settings.update(seed=0)
    settings.update(kwargs)
    env = env_id if n_envs == 1 else make_vec_env(env_id, n_envs=n_envs, seed=settings["seed"], vec_env_cls=DummyVecEnv)
    return model_class("MlpPolicy", env, **settings)


def observations(env_id: str, n: int = 5) -> np.ndarray:
    """``n`` observations of ``env_id``'s observation space, the same on every call."""
    space = gym.make(env_id).observation_space
    space.seed(0)
    return np.stack([space.sample() for _ in range(n)])


def in_bounds(actions: np.ndarray, env_id: str) -> bool:
    """Whether ``actions`` lie in ``env_id``'s action box (float32 rounding allowed)."""
    space = gym.make(env_id).action_space
    return bool(np.all(actions >= space.low - 1e-7) and np.all(actions <= space.high + 1e-7))
