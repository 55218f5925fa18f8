"""
The rollout budget: with an episode-based ``train_freq``, a rollout of PIP or CACLA also ends once ``learn()``'s
``total_timesteps`` are collected, and those steps are trained on.

SB3's ``collect_rollouts`` goes on to the end of the episode (forever in an environment whose episodes never end).
:func:`collect_within_budget` collects the rollout with SB3's own ``collect_rollouts``, one step per call, and stops
at ``train_freq``'s episodes or at the budget; :class:`StepCallback` hands each step's callback calls on, leaving the
rollout's start and end to the whole rollout. A rollout whose episodes end before the budget whatever happens (their
time limit says so, :meth:`RolloutBudget.may_be_reached`) is SB3's rollout in one call. A ``train_freq`` in steps keeps
SB3's rule (the last rollout is collected whole).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import RolloutReturn, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv

from sb3_pip.common.env_defaults import env_attr

__all__ = ["ONE_STEP", "RolloutBudget", "StepCallback", "collect_within_budget", "episode_step_limit"]

#: the ``train_freq`` of one call of SB3's ``collect_rollouts`` inside a rollout
ONE_STEP = TrainFreq(1, TrainFrequencyUnit.STEP)


@dataclass
class RolloutBudget:
    """Where ``learn()`` stands: its ``total_timesteps`` and the environment steps of the rollout under way."""

    #: ``learn()``'s ``total_timesteps``, as ``_setup_learn`` returns it (past ``num_timesteps`` when it goes on)
    total_timesteps: int = 0
    #: environment steps (one per call of ``env.step``, all envs together) collected in the current rollout
    rollout_steps: int = 0
    #: the most steps an episode of the training environment takes (:func:`episode_step_limit`), or ``None``
    episode_limit: int | None = None

    def ends_rollouts(self, train_freq: TrainFreq) -> bool:
        """Whether a rollout ends at the budget: with an episode-based ``train_freq``."""
        return train_freq.unit == TrainFrequencyUnit.EPISODE

    def may_be_reached(self, num_timesteps: int, train_freq: TrainFreq, n_envs: int) -> bool:
        """Whether a rollout of ``train_freq`` episodes from ``num_timesteps`` can reach ``total_timesteps`` before it
        ends: always without an episode limit; with one, its episodes end within ``frequency * episode_limit`` steps."""
        if self.episode_limit is None:
            return True
        return num_timesteps + train_freq.frequency * self.episode_limit * n_envs > self.total_timesteps

    def another_step_follows(self, num_timesteps: int, train_freq: TrainFreq) -> bool:
        """After an environment step of ``learn()``: whether another one follows, in this rollout or in the next (a
        rollout in steps goes on until ``train_freq`` is collected, past ``total_timesteps`` if need be; one in
        episodes ends at ``total_timesteps``)."""
        if num_timesteps < self.total_timesteps:
            return True
        return not self.ends_rollouts(train_freq) and should_collect_more_steps(train_freq, self.rollout_steps, 0)


def episode_step_limit(env: VecEnv | None) -> int | None:
    """The most steps an episode of ``env`` takes: the ``max_episode_steps`` of its spec, which Gymnasium's
    ``TimeLimit`` reports (the spec of an environment without one has none); ``None`` where there is none."""
    limit = getattr(env_attr(env, "spec"), "max_episode_steps", None)
    return limit if isinstance(limit, int) and limit >= 1 else None


class StepCallback(BaseCallback):
    """
    The callback of one step's call of SB3's ``collect_rollouts`` within a rollout: hands ``on_step`` and
    ``update_locals`` on to the rollout's ``callback``, with the rollout's counts and ``train_freq`` in the locals,
    and leaves ``on_rollout_start``/``on_rollout_end`` to the whole rollout.

    :param callback: the rollout's callback (as ``learn()`` built it)
    :param train_freq: the rollout's ``train_freq``
    :param steps: steps the rollout collected before this one
    :param episodes: episodes the rollout finished before this step
    """

    def __init__(self, callback: BaseCallback, train_freq: TrainFreq, steps: int, episodes: int) -> None:
        super().__init__()
        self.callback, self.train_freq, self.steps, self.episodes = callback, train_freq, steps, episodes

    def on_rollout_start(self) -> None:
        pass  # the rollout's, called once by collect_within_budget

    def on_rollout_end(self) -> None:
        pass  # likewise

    def update_locals(self, locals_: dict[str, Any]) -> None:
        self.callback.update_locals(
            {
                **locals_,
                "callback": self.callback,
                "train_freq": self.train_freq,
                "num_collected_steps": self.steps + locals_["num_collected_steps"],
                "num_collected_episodes": self.episodes + locals_["num_collected_episodes"],
            }
        )

    def on_step(self) -> bool:
        return self.callback.on_step()

    def _on_step(self) -> bool:
        return True  # not called: on_step hands on


def collect_within_budget(
    collect_step: Callable[[BaseCallback], RolloutReturn],
    env: VecEnv,
    callback: BaseCallback,
    train_freq: TrainFreq,
    budget_spent: Callable[[], bool],
) -> RolloutReturn:
    """
    A rollout of ``train_freq`` episodes, collected one step per call of ``collect_step``, that also ends before a
    step once ``budget_spent()`` (and at least one step is collected): SB3's rollout loop, as it is, but for the
    budget.

    :param collect_step: collects one environment step with the callback it is given (SB3's ``collect_rollouts``
        with ``train_freq=ONE_STEP``)
    :param env: the training environment
    :param callback: the rollout's callback
    :param train_freq: the rollout's ``train_freq`` (in episodes)
    :param budget_spent: whether ``learn()``'s ``total_timesteps`` are collected
    :return: the rollout's steps (of all envs) and episodes, and whether training goes on
    """
    callback.on_rollout_start()
    steps, episodes = 0, 0
    while should_collect_more_steps(train_freq, steps, episodes) and not (steps > 0 and budget_spent()):
        rollout = collect_step(StepCallback(callback, train_freq, steps, episodes))
        steps += rollout.episode_timesteps // env.num_envs
        episodes += rollout.n_episodes
        if not rollout.continue_training:  # a callback stopped training: SB3 then skips on_rollout_end too
            return RolloutReturn(steps * env.num_envs, episodes, continue_training=False)
    callback.on_rollout_end()
    return RolloutReturn(steps * env.num_envs, episodes, continue_training=True)
