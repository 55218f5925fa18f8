"""DeepMind Control tasks (through shimmy) as Gymnasium environments: action repeat, flat float32 observations.

Every task of the dm_control suite (:data:`DMC_SUITE_TASKS`) is registered by ``import sparse_envs`` under the id
:func:`dmc_env_id` gives it (``DMC`` + the domain and task in CamelCase + ``-v0``: ``DMCBallInCupCatch-v0``,
``DMCCartpoleSwingupSparse-v0`` ...), with action repeat 2 and ``max_episode_steps=500``: DeepMind Control's episodes
last 1,000 simulator steps, so an episode is 500 agent steps. TD-MPC2, DreamerV3, MR.Q and the SAC results published
beside TD-MPC2 run DeepMind Control with each action repeated twice too, and count their budgets in **simulator
steps** (agent steps x action repeat): 100k simulator steps are 50k agent steps, 100 episodes.

Registering needs nothing installed; making an environment needs the ``dmc`` extra (``pip install 'sb3-pip[dmc]'``:
shimmy and dm_control). :func:`make_dm_control` makes any task with any action repeat.
"""

from __future__ import annotations

import math
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

__all__ = [
    "DMC_ACTION_REPEAT",
    "DMC_EPISODE_SIMULATOR_STEPS",
    "DMC_SUITE_TASKS",
    "ActionRepeat",
    "dmc_env_id",
    "dmc_registrations",
    "make_dm_control",
]

#: The ``(domain, task)`` pairs of the dm_control suite (``dm_control.suite.ALL_TASKS`` of dm_control 1.0, which a
#: test compares with the installed dm_control): kept here so that ``import sparse_envs`` registers them without
#: importing dm_control (slow, and an optional extra).
DMC_SUITE_TASKS: tuple[tuple[str, str], ...] = (
    ("acrobot", "swingup"),
    ("acrobot", "swingup_sparse"),
    ("ball_in_cup", "catch"),
    ("cartpole", "balance"),
    ("cartpole", "balance_sparse"),
    ("cartpole", "swingup"),
    ("cartpole", "swingup_sparse"),
    ("cartpole", "two_poles"),
    ("cartpole", "three_poles"),
    ("cheetah", "run"),
    ("dog", "stand"),
    ("dog", "walk"),
    ("dog", "trot"),
    ("dog", "run"),
    ("dog", "fetch"),
    ("finger", "spin"),
    ("finger", "turn_easy"),
    ("finger", "turn_hard"),
    ("fish", "upright"),
    ("fish", "swim"),
    ("hopper", "stand"),
    ("hopper", "hop"),
    ("humanoid", "stand"),
    ("humanoid", "walk"),
    ("humanoid", "run"),
    ("humanoid", "run_pure_state"),
    ("humanoid_CMU", "stand"),
    ("humanoid_CMU", "walk"),
    ("humanoid_CMU", "run"),
    ("lqr", "lqr_2_1"),
    ("lqr", "lqr_6_2"),
    ("manipulator", "bring_ball"),
    ("manipulator", "bring_peg"),
    ("manipulator", "insert_ball"),
    ("manipulator", "insert_peg"),
    ("pendulum", "swingup"),
    ("point_mass", "easy"),
    ("point_mass", "hard"),
    ("quadruped", "walk"),
    ("quadruped", "run"),
    ("quadruped", "escape"),
    ("quadruped", "fetch"),
    ("reacher", "easy"),
    ("reacher", "hard"),
    ("stacker", "stack_2"),
    ("stacker", "stack_4"),
    ("swimmer", "swimmer6"),
    ("swimmer", "swimmer15"),
    ("walker", "stand"),
    ("walker", "walk"),
    ("walker", "run"),
)

#: The action repeat of the registered ids (simulator steps per agent step).
DMC_ACTION_REPEAT = 2
#: The length of a DeepMind Control episode in simulator steps (every suite task but ``lqr``, which sets no time limit;
#: its ids end its episodes there too).
DMC_EPISODE_SIMULATOR_STEPS = 1_000


def _camel(name: str) -> str:
    return "".join(part[:1].upper() + part[1:] for part in name.split("_"))


def dmc_env_id(domain: str, task: str) -> str:
    """
    The Gymnasium id of a dm_control suite task: ``"DMC"`` + the domain and the task in CamelCase + ``"-v0"``.

    >>> dmc_env_id("ball_in_cup", "catch"), dmc_env_id("finger", "turn_hard"), dmc_env_id("humanoid_CMU", "run")
    ('DMCBallInCupCatch-v0', 'DMCFingerTurnHard-v0', 'DMCHumanoidCMURun-v0')

    :param domain: the suite's domain, e.g. ``"cartpole"``
    :param task: the domain's task, e.g. ``"swingup_sparse"``
    """
    return f"DMC{_camel(domain)}{_camel(task)}-v0"


def dmc_registrations() -> dict[str, dict[str, Any]]:
    """The ``gymnasium.register`` arguments of every suite task's id: :func:`make_dm_control` with
    ``domain_task="<domain>-<task>"``, action repeat 2, ``max_episode_steps=500``."""
    steps = math.ceil(DMC_EPISODE_SIMULATOR_STEPS / DMC_ACTION_REPEAT)
    return {
        dmc_env_id(domain, task): {
            "entry_point": "sparse_envs.deepmind_control:make_dm_control",
            "kwargs": {"domain_task": f"{domain}-{task}", "action_repeat": DMC_ACTION_REPEAT},
            "max_episode_steps": steps,
        }
        for domain, task in DMC_SUITE_TASKS
    }


class ActionRepeat(gym.Wrapper):
    """
    Repeat each action ``repeat`` times, summing the rewards; stops early when the episode ends.

    :param env: the environment
    :param repeat: how many simulator steps one agent step makes, >= 1
    """

    def __init__(self, env: gym.Env, repeat: int) -> None:
        if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
            raise ValueError(f"`repeat` must be an int >= 1, got {repeat!r}.")
        super().__init__(env)
        self.repeat = repeat

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        total = 0.0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info


def make_dm_control(domain_task: str, action_repeat: int = 2, flatten: bool = True, **kwargs: Any) -> gym.Env:
    """
    A DeepMind Control suite task through shimmy, with action repeat and (by default) flat float32 observations.

    The registered ids (``DMCCheetahRun-v0`` ...) are this with ``action_repeat=2``; another repeat, e.g. 4 (250
    agent steps an episode)::

        env = make_dm_control("cheetah-run", action_repeat=4)
        # or, keeping the registered id's time limit in line: gym.make("DMCCheetahRun-v0", action_repeat=4,
        # max_episode_steps=250)

    Budgets on DeepMind Control are counted in simulator steps: agent steps x ``action_repeat``.

    :param domain_task: ``"<domain>-<task>"`` of the suite, e.g. ``"ball_in_cup-catch"`` or ``"cartpole-swingup_sparse"``
        (:data:`DMC_SUITE_TASKS`; shimmy's id is ``dm_control/<domain_task>-v0``)
    :param action_repeat: simulator steps per agent step, >= 1
    :param flatten: flatten the Dict observation into one float32 vector (every SB3 ``MlpPolicy`` can use it)
    :param kwargs: passed to ``gymnasium.make`` of shimmy's id (e.g. ``render_mode``)
    :raises ImportError: without shimmy and dm_control (the ``dmc`` extra)
    :raises ValueError: for a ``domain_task`` that is not a suite task
    """
    domain, _, task = domain_task.partition("-")
    if (domain, task) not in DMC_SUITE_TASKS:
        known = ", ".join(f"{d}-{t}" for d, t in DMC_SUITE_TASKS)
        raise ValueError(f"{domain_task!r} is not a task of the dm_control suite ('<domain>-<task>'): use one of {known}.")
    try:
        import dm_control  # noqa: F401
        import shimmy
    except ImportError as error:  # pragma: no cover - depends on the installed extras
        raise ImportError(
            f"DeepMind Control tasks ({domain_task}) need shimmy and dm_control: pip install 'sb3-pip[dmc]' "
            "(or 'shimmy[dm-control]')."
        ) from error
    gym.register_envs(shimmy)
    env = ActionRepeat(gym.make(f"dm_control/{domain_task}-v0", **kwargs), action_repeat)
    if flatten:
        env = gym.wrappers.DtypeObservation(gym.wrappers.FlattenObservation(env), np.float32)
    return env
