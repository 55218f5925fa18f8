"""Sparse-reward benchmark environments (installed as the ``sparse_envs`` package).

Importing the package registers, with Gymnasium:

* ``ContinuousGridWorld-v0`` -> :class:`ContinuousGridWorldEnv` (``max_episode_steps=15``)
* ``SparsePendulum-v0`` -> :class:`SparsePendulumEnv` (``max_episode_steps=100``)
* every task of DeepMind Control's suite, ``DMC<Domain><Task>-v0`` (``DMCPendulumSwingup-v0``,
  ``DMCCartpoleSwingupSparse-v0``, ``DMCBallInCupCatch-v0``, ``DMCWalkerWalk-v0`` ...: 51 ids,
  :data:`~sparse_envs.deepmind_control.DMC_SUITE_TASKS`), through shimmy with action repeat 2
  (``max_episode_steps=500`` agent steps, 1,000 simulator steps) and flat float32 observations
  (:func:`~sparse_envs.deepmind_control.make_dm_control`; registering them needs nothing, making one needs the
  ``dmc`` extra)

Processes that have not imported the package (e.g. ``SubprocVecEnv`` workers started with forkserver/spawn) can use
the ids ``"sparse_envs:ContinuousGridWorld-v0"`` and ``"sparse_envs:SparsePendulum-v0"``, which make Gymnasium import
the package first.

Both environments expose ``env.unwrapped.transition(obs, action)``, a batched exact torch model of ``step``.
"""

from __future__ import annotations

import gymnasium

from .deepmind_control import dmc_env_id, dmc_registrations, make_dm_control
from .grid_world import ContinuousGridWorldEnv
from .sparse_pendulum import SparsePendulumEnv

__all__ = [
    "CONTINUOUS_GRID_WORLD_ID",
    "SPARSE_PENDULUM_ID",
    "ContinuousGridWorldEnv",
    "SparsePendulumEnv",
    "dmc_env_id",
    "make_dm_control",
    "register_envs",
]

CONTINUOUS_GRID_WORLD_ID = "ContinuousGridWorld-v0"
SPARSE_PENDULUM_ID = "SparsePendulum-v0"

_REGISTRATIONS: dict[str, dict[str, object]] = {
    CONTINUOUS_GRID_WORLD_ID: {"entry_point": "sparse_envs.grid_world:ContinuousGridWorldEnv", "max_episode_steps": 15},
    SPARSE_PENDULUM_ID: {"entry_point": "sparse_envs.sparse_pendulum:SparsePendulumEnv", "max_episode_steps": 100},
    # every DeepMind Control suite task: action repeat 2, 500 agent steps (1,000 simulator steps) an episode
    **dmc_registrations(),
}


def register_envs() -> None:
    """Register the environments with Gymnasium; calling it again (or re-importing) is a no-op."""
    for env_id, kwargs in _REGISTRATIONS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, **kwargs)


register_envs()
