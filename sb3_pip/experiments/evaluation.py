"""
Evaluation during training: deterministic episodes through SB3's ``evaluate_policy``, from the same start states at
every evaluation point, on each environment's evaluation mode, with the success rate from ``info["is_success"]``. The
episodes of an evaluation run side by side, one environment each, so that PIP plans for all of them in one batched
step.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_pip.experiments.envs import eval_env_kwargs

#: The first evaluation episode of the run with seed ``k`` starts from ``reset(seed=EVAL_SEED + 1000 * k)``, the next
#: from ``EVAL_SEED + 1000 * k + 1`` and so on, at every evaluation point.
EVAL_SEED = 100_000


class SeededStarts(gym.Wrapper):
    """
    Seeds the resets that come without a seed: ``first_seed``, ``first_seed + 1`` ... counted from :meth:`rewind`, so
    that a vectorized environment's automatic resets repeat the same start states at every evaluation.

    :param env: the environment
    :param first_seed: the seed of the first reset after :meth:`rewind`
    """

    def __init__(self, env: gym.Env, first_seed: int) -> None:
        super().__init__(env)
        self.first_seed = first_seed
        self.next_seed = first_seed

    def rewind(self, offset: int = 0) -> None:
        """Start the seeds again from ``first_seed + offset``."""
        self.next_seed = self.first_seed + offset

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if seed is None:
            seed, self.next_seed = self.next_seed, self.next_seed + 1
        return self.env.reset(seed=seed, options=options)


def make_eval_env(env_id: str, seed: int, n_envs: int = 1) -> VecEnv:
    """
    The evaluation environment of a run: ``env_id`` in its evaluation mode (:data:`~sb3_pip.experiments.envs.EVAL_ENV_KWARGS`)
    with seeded starts (:data:`EVAL_SEED`), monitored, ``n_envs`` of them in a ``DummyVecEnv``. Whatever ``n_envs``,
    :func:`evaluate_episodes` starts the ``i``-th episode of an evaluation from ``reset(seed=EVAL_SEED + 1000 * seed
    + i)``; with as many environments as episodes each runs one, and a policy that acts on a batch (PIP plans for all
    environments in one step) acts for all episodes at once.

    :param env_id: a registered Gymnasium id
    :param seed: the run's seed
    :param n_envs: environments side by side (best: the episodes of an evaluation)
    """
    import sparse_envs  # noqa: F401  (registers the environments)

    if n_envs < 1:
        raise ValueError(f"n_envs={n_envs}: the evaluation needs at least one environment")

    def make() -> gym.Env:
        return Monitor(SeededStarts(gym.make(env_id, **eval_env_kwargs(env_id)), EVAL_SEED + 1000 * seed))

    return DummyVecEnv([make] * n_envs)


def evaluate(model: Any, eval_env: VecEnv, n_episodes: int) -> tuple[float | None, float]:
    """
    Deterministic episodes (``evaluate_policy(..., deterministic=True)``) from the seeded starts of ``eval_env``.

    :param model: the algorithm (or policy) to evaluate
    :param eval_env: from :func:`make_eval_env`
    :param n_episodes: episodes to run
    :return: the success rate (``info["is_success"]`` at the last step; ``None`` if the environment does not report it)
        and the mean return
    """
    success_rate, returns = evaluate_episodes(model, eval_env, n_episodes)
    return success_rate, float(np.mean(returns))


def evaluate_episodes(model: Any, eval_env: VecEnv, n_episodes: int) -> tuple[float | None, list[float]]:
    """
    The episodes of :func:`evaluate` one by one.

    :param model: the algorithm (or policy) to evaluate
    :param eval_env: from :func:`make_eval_env`
    :param n_episodes: episodes to run
    :return: the success rate (``None`` if the environment does not report it) and the return of each episode
    """
    # evaluate_policy runs (n_episodes + i) // n_envs episodes on env i: its first episode is the one after those of
    # envs 0 .. i-1, so that the start states are those of episodes 0 .. n_episodes - 1 whatever n_envs
    counts = [(n_episodes + i) // eval_env.num_envs for i in range(eval_env.num_envs)]
    for i, offset in enumerate(np.cumsum([0, *counts[:-1]])):
        eval_env.env_method("rewind", int(offset), indices=i)
    successes: list[bool] = []

    def record_success(locals_: dict[str, Any], _globals: dict[str, Any]) -> None:
        if locals_["done"] and "is_success" in locals_["info"]:
            successes.append(bool(locals_["info"]["is_success"]))

    returns, _ = evaluate_policy(
        model, eval_env, n_eval_episodes=n_episodes, deterministic=True, return_episode_rewards=True, callback=record_success
    )
    return (float(np.mean(successes)) if successes else None), [float(r) for r in returns]


class _EvalCallback(BaseCallback):
    """
    What the episode- and step-budget callbacks share: the evaluation environment and settings, the count of training
    episodes and their success flags, and the list of evaluations.

    :param eval_env: from :func:`make_eval_env`
    :param eval_every: training episodes or environment steps between evaluations
    :param eval_episodes: episodes per evaluation
    """

    def __init__(self, eval_env: VecEnv, eval_every: int, eval_episodes: int) -> None:
        super().__init__()
        self.eval_env = eval_env
        self.eval_every, self.eval_episodes = eval_every, eval_episodes
        self.episodes = 0
        #: one dict per evaluation: for the episode budget ``episode``, ``timesteps``, ``success_rate``,
        #: ``mean_return``, ``eval_s``; for the step budget ``step`` (its point in the budget), ``timesteps`` (the
        #: model's ``num_timesteps``), ``episode`` (training episodes finished), ``success_rate``, ``mean_return``,
        #: ``std_return``, ``returns`` (of each episode) and ``eval_s``
        self.evals: list[dict[str, Any]] = []
        #: ``info["is_success"]`` at the end of each training episode (``None`` where it is missing)
        self.successes: list[bool | None] = []
        #: called (without arguments) at the first start of a rollout after an evaluation (or after
        #: :attr:`checkpoint_every` steps since the last call) where the last step ended the episode of every
        #: environment, i.e. after the updates that followed it: the trainer saves a checkpoint there
        self.on_checkpoint: Callable[[], None] | None = None
        #: steps (``num_timesteps``) after which a checkpoint is due even without an evaluation (``None``: never)
        self.checkpoint_every: int | None = None
        self._last_checkpoint = 0
        self._evaluated_since_checkpoint = False
        self._episodes_ended = False
        #: the steps (``num_timesteps``) at which the run was taken up from a checkpoint
        self.resumed_at: list[int] = []

    def _count_episodes(self) -> None:
        """Count the training episodes that ended at this step and record their success flags."""
        dones = self.locals["dones"]
        for done, info in zip(dones, self.locals["infos"], strict=True):
            if done:
                self.episodes += 1
                self.successes.append(bool(info["is_success"]) if "is_success" in info else None)
        self._episodes_ended = bool(np.all(dones))

    def _evaluated(self) -> None:
        """After an evaluation: the next checkpoint is due."""
        self._evaluated_since_checkpoint = True

    def _checkpoint_due(self) -> bool:
        """Whether a checkpoint is due: after an evaluation, or :attr:`checkpoint_every` steps after the last one."""
        if self._evaluated_since_checkpoint:
            return True
        return self.checkpoint_every is not None and self.num_timesteps >= self._last_checkpoint + self.checkpoint_every

    def _on_rollout_start(self) -> None:
        if self.on_checkpoint is not None and self._episodes_ended and self._checkpoint_due():
            self._evaluated_since_checkpoint = False
            self._last_checkpoint = int(self.num_timesteps)
            self.on_checkpoint()

    def state_dict(self) -> dict[str, Any]:
        """What a resumed run needs of the callback (JSON-serializable): its counts and evaluations so far."""
        return {
            "episodes": self.episodes,
            "evals": self.evals,
            "successes": self.successes,
            "resumed_at": self.resumed_at,
            "last_checkpoint": self._last_checkpoint,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Go on from a :meth:`state_dict`."""
        self.episodes, self.evals, self.successes = int(state["episodes"]), list(state["evals"]), list(state["successes"])
        self.resumed_at = list(state["resumed_at"])
        self._last_checkpoint = int(state.get("last_checkpoint", 0))


class EpisodeEvalCallback(_EvalCallback):
    """
    Counts training episodes, evaluates every ``eval_every`` of them (and after the last), and stops training after
    ``episodes``. The evaluation of an episode count runs at the start of the next rollout, i.e. after the updates that
    followed that episode (PIP and CACLA update at the end of each episode: their evaluation includes that update).

    :param eval_env: from :func:`make_eval_env`
    :param episodes: training episodes
    :param eval_every: training episodes between evaluations
    :param eval_episodes: episodes per evaluation
    """

    def __init__(self, eval_env: VecEnv, episodes: int, eval_every: int, eval_episodes: int) -> None:
        super().__init__(eval_env, eval_every, eval_episodes)
        self.n_episodes = episodes
        self.pending = False
        self.finished = False

    def _evaluate(self) -> None:
        self.pending = False
        start = time.perf_counter()
        success_rate, mean_return = evaluate(self.model, self.eval_env, self.eval_episodes)
        self.evals.append(
            dict(
                episode=self.episodes,
                timesteps=int(self.num_timesteps),
                success_rate=success_rate,
                mean_return=mean_return,
                eval_s=round(time.perf_counter() - start, 2),
            )
        )
        self._evaluated()

    def _on_step(self) -> bool:
        if self.finished:
            return False
        before = self.episodes
        self._count_episodes()
        # an evaluation is due where the count passed a multiple of eval_every, or the budget
        if self.episodes // self.eval_every > before // self.eval_every or self.episodes >= self.n_episodes:
            self.pending = True
        self.finished = self.episodes >= self.n_episodes
        return True

    def _on_rollout_start(self) -> None:
        if self.pending:
            self._evaluate()
        super()._on_rollout_start()

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "pending": self.pending, "finished": self.finished}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.pending, self.finished = bool(state["pending"]), bool(state["finished"])

    def _on_training_end(self) -> None:
        if self.pending:
            self._evaluate()


class StepEvalCallback(_EvalCallback):
    """
    Evaluates every ``eval_every`` environment steps, as SB3's ``EvalCallback`` does (the model as updated by that
    step), and stops training after ``steps``: the evaluation of the last step runs when training ends, after the
    updates that followed it. ``model.learn(steps)`` stops there by itself (PIP and CACLA also inside an episode, after
    an update on its steps so far), except for an SB3 algorithm that updates once per episode and is inside an
    episode: it is stopped at the step past the budget, which SB3 takes but stores not (the episode's part within the
    budget is left without its update).

    :param eval_env: from :func:`make_eval_env`
    :param steps: training environment steps (counted as ``num_timesteps``: over all environments of a ``VecEnv``)
    :param eval_every: environment steps between evaluations
    :param eval_episodes: episodes per evaluation
    """

    def __init__(self, eval_env: VecEnv, steps: int, eval_every: int, eval_episodes: int) -> None:
        super().__init__(eval_env, eval_every, eval_episodes)
        self.steps = steps
        self.next_eval = min(eval_every, steps)

    def _evaluate(self, step: int) -> None:
        start = time.perf_counter()
        success_rate, returns = evaluate_episodes(self.model, self.eval_env, self.eval_episodes)
        self.evals.append(
            dict(
                step=step,
                timesteps=int(min(self.num_timesteps, self.steps)),
                episode=self.episodes,
                success_rate=success_rate,
                mean_return=float(np.mean(returns)),
                std_return=float(np.std(returns)),
                returns=returns,
                eval_s=round(time.perf_counter() - start, 2),
            )
        )
        self._evaluated()

    def _on_step(self) -> bool:
        if self.num_timesteps > self.steps:
            return False
        self._count_episodes()
        if self.next_eval < self.steps and self.num_timesteps >= self.next_eval:  # the last period's mark passed
            mark = self.next_eval + (self.num_timesteps - self.next_eval) // self.eval_every * self.eval_every
            self._evaluate(mark)
            self.next_eval = mark + self.eval_every
        return True

    def _on_training_end(self) -> None:
        if not self.evals or self.evals[-1]["step"] < self.steps:
            self._evaluate(min(self.steps, int(self.num_timesteps)))

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "next_eval": self.next_eval}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.next_eval = int(state["next_eval"])
