"""
The base class of the off-policy algorithms of sb3-pip (PIP, CACLA): an SB3 ``OffPolicyAlgorithm`` with a state-value
critic.

Its parts live by role beside it: the arguments and their checks (:mod:`~sb3_pip.common.critic_arguments`), the
environment's defaults (:mod:`~sb3_pip.common.env_defaults`), the files (:mod:`~sb3_pip.common.model_files`), the
rollout budget (:mod:`~sb3_pip.common.rollout_budget`), the non-finite guard (:mod:`~sb3_pip.common.finite_guard`) and
the coordinates under wrappers (:mod:`~sb3_pip.common.coordinates`).

It overrides these documented methods of SB3's ``OffPolicyAlgorithm`` (and calls SB3's in each): ``_wrap_env`` (the
non-finite guard and flat observations), ``get_env`` (without the guard), ``_convert_train_freq`` (episodes with
several envs), ``_setup_learn`` (``learn()``'s budget), ``collect_rollouts`` (the budget, with an episode-based
``train_freq``), ``_sample_action`` (random actions from a non-finite observation),
``_store_transition`` (episode ends, the standardised features' statistics, leaving a non-finite step out),
``dump_logs`` (``rollout/non_finite_skipped``), ``learn`` and ``predict`` (torch threads), ``set_env`` and ``save``
(the statistics of a ``VecNormalize``, which the policy inverts), and, through
:class:`~sb3_pip.common.model_files.ModelFiles`, the file methods.
"""

from __future__ import annotations

import io
import os
import warnings
from collections.abc import Iterable
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    ReplayBufferSamples,
    RolloutReturn,
    Schedule,
    TrainFreq,
)
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_wrapper
from torch import nn

from sb3_pip.common.checks import check_device, check_int_arg
from sb3_pip.common.coordinates import RewardsOnly, check_normalizer_position
from sb3_pip.common.critic_arguments import check_critic_arguments, convert_episode_train_freq, split_policy_and_env
from sb3_pip.common.env_defaults import default_features_kwargs
from sb3_pip.common.env_defaults import env_attr as env_attr  # re-exported: its home before the split
from sb3_pip.common.features import update_normalizers
from sb3_pip.common.finite_guard import VecFiniteGuard, guard_finite, non_finite_problem, taken_back
from sb3_pip.common.flatten import VecFlattenObservation, flatten_dict_observations
from sb3_pip.common.images import refuse_images
from sb3_pip.common.model_files import ModelFiles
from sb3_pip.common.n_step_buffer import StepwiseNStepReplayBuffer
from sb3_pip.common.rollout_budget import ONE_STEP, RolloutBudget, collect_within_budget, episode_step_limit
from sb3_pip.common.threads import torch_threads, with_torch_threads
from sb3_pip.common.timing import PhaseClock

SelfValueCriticAlgorithm = TypeVar("SelfValueCriticAlgorithm", bound="ValueCriticAlgorithm")

#: environment steps of ``learn()`` without an argument: 100 pendulum episodes
DEFAULT_TOTAL_TIMESTEPS = 10_000


class ValueCriticAlgorithm(ModelFiles):
    """
    Base of PIP and CACLA: an SB3 off-policy algorithm whose critic is a state-value network ``V(s)`` learned by TD(0)
    from a replay buffer, bootstrapping from a target copy or, with ``tau=1`` and ``target_update_interval=1``, from
    itself. It takes an environment id in place of the policy
    (:func:`~sb3_pip.common.critic_arguments.split_policy_and_env`), needs 1-D ``Box`` spaces, and converts an
    episode-based ``train_freq`` for several envs (:func:`~sb3_pip.common.critic_arguments.convert_episode_train_freq`).
    Subclasses build their networks in ``_setup_model``.

    :param policy: the policy class or its alias; an environment id given here with no ``env`` is the environment
    :param env: the environment (or its registered id)
    :param learning_rate: critic learning rate (a constant or a schedule of the remaining progress)
    :param buffer_size: replay buffer size
    :param learning_starts: uniformly random actions for this many steps
    :param batch_size: minibatch size of the updates
    :param tau: soft-update coefficient of the critic's target network, in ``(0, 1]``
    :param gamma: discount factor
    :param train_freq: update every ``train_freq`` steps, or ``(n, "episode")``
    :param gradient_steps: gradient steps per update (``-1``: as many as environment steps collected)
    :param target_update_interval: update the critic's target network every this many gradient steps, >= 1
    :param action_noise: exploration noise added to the policy's actions (``None``: none)
    :param replay_buffer_class: replay buffer class (``None``: SB3's ``ReplayBuffer``)
    :param replay_buffer_kwargs: its keyword arguments
    :param optimize_memory_usage: SB3's memory-efficient replay buffer
    :param n_steps: n-step returns for the critic (1: TD(0))
    :param policy_kwargs: keyword arguments of the policy
    :param stats_window_size: window of the rollout statistics
    :param tensorboard_log: TensorBoard log folder (runs are named after the algorithm, e.g. ``PIP_<n>``)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param _init_setup_model: ``False`` while SB3's ``load()`` rebuilds the model (no environment needed)
    :param skip_non_finite: what a NaN or infinite observation, reward or action does as it enters the replay buffer
        (found by the environment's :class:`~sb3_pip.common.finite_guard.VecFiniteGuard`): ``False`` raises a
        ``ValueError`` naming it, the env and the step; ``True`` leaves that step's transitions out (of every env: the
        buffer stores them together), warns and counts them (``rollout/non_finite_skipped``)
    :param torch_threads: torch threads while ``learn()`` and ``predict()`` run (torch's own setting is given back when
        they return); ``None`` leaves torch's setting alone
    """

    def __init__(
        self,
        policy: Any,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        buffer_size: int,
        learning_starts: int,
        batch_size: int,
        tau: float,
        gamma: float,
        train_freq: int | tuple[int, str],
        gradient_steps: int,
        target_update_interval: int,
        action_noise: ActionNoise | None,
        replay_buffer_class: type[ReplayBuffer] | None,
        replay_buffer_kwargs: dict[str, Any] | None,
        optimize_memory_usage: bool,
        n_steps: int,
        policy_kwargs: dict[str, Any] | None,
        stats_window_size: int,
        tensorboard_log: str | None,
        verbose: int,
        seed: int | None,
        device: th.device | str,
        _init_setup_model: bool,
        skip_non_finite: bool = False,
        torch_threads: int | None = 1,
    ) -> None:
        policy, env = split_policy_and_env(type(self).__name__, policy, env, self.policy_aliases, _init_setup_model)
        env = refuse_images(type(self).__name__, policy, env, verbose)  # the shape as given, before SB3's transpose
        check_int_arg(stats_window_size, "stats_window_size", 1, ": the episodes the rollout statistics average over")
        check_device(device, allow_auto=True)
        try:
            super().__init__(
                policy=policy,
                env=env,
                learning_rate=learning_rate,
                buffer_size=buffer_size,
                learning_starts=learning_starts,
                batch_size=batch_size,
                tau=tau,
                gamma=gamma,
                train_freq=train_freq,
                gradient_steps=gradient_steps,
                action_noise=action_noise,
                replay_buffer_class=replay_buffer_class,
                replay_buffer_kwargs=replay_buffer_kwargs,
                optimize_memory_usage=optimize_memory_usage,
                n_steps=n_steps,
                policy_kwargs=policy_kwargs,
                stats_window_size=stats_window_size,
                tensorboard_log=tensorboard_log,
                verbose=verbose,
                device=device,
                support_multi_env=True,
                seed=seed,
                sde_support=False,
                supported_action_spaces=None,  # checked in _check_critic_arguments, with a ValueError
            )
        except AssertionError as error:  # SB3 asserts finite action bounds; say which and what to do
            space = getattr(self, "action_space", None)
            if isinstance(space, spaces.Box) and not (np.isfinite(space.low).all() and np.isfinite(space.high).all()):
                raise ValueError(
                    f"{type(self).__name__} needs finite action bounds, got {space}: declare the range of actions "
                    "the environment accepts as its action_space's low and high (actions are searched and scaled "
                    "within them)."
                ) from error
            raise
        self.target_update_interval = target_update_interval
        self.skip_non_finite = skip_non_finite
        self.torch_threads = torch_threads
        #: ``learn()``'s total and the steps of the rollout under way (see :meth:`collect_rollouts`)
        self.rollout_budget = RolloutBudget()
        #: seconds of ``learn()`` per phase (``time/<phase>_s`` in the logs), from zero at each ``reset_num_timesteps``
        self.phase_clock = PhaseClock()
        #: environment transitions left out of the replay buffer for a non-finite value (``skip_non_finite=True``)
        self.non_finite_skipped = 0
        #: the ``Dict`` observation space of the environment before it was flattened (``None``: it was a ``Box``), so
        #: that :meth:`predict` takes that environment's own observations; saved with the model
        flattener = unwrap_vec_wrapper(self.env, VecFlattenObservation) if self.env is not None else None
        self.dict_observation_space = flattener.dict_space if flattener is not None else None

    # --- construction ---------------------------------------------------------------------------------------------

    def _check_critic_arguments(self) -> None:
        """The spaces and every argument of this base class
        (:func:`~sb3_pip.common.critic_arguments.check_critic_arguments`)."""
        check_critic_arguments(self)

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, then ``Dict`` observations of ``Box`` entries flattened into one vector
        (:class:`~sb3_pip.common.flatten.VecFlattenObservation`: the critic, model and planner work on 1-D Boxes), and,
        outermost, the non-finite guard (:class:`~sb3_pip.common.finite_guard.VecFiniteGuard`), which sees what the
        policy sees."""
        return guard_finite(flatten_dict_observations(OffPolicyAlgorithm._wrap_env(env, verbose, monitor_wrapper)))

    def get_env(self) -> VecEnv | None:
        """SB3's training environment, as SB3 wrapped it: without the non-finite guard, which only the training loop
        needs, so that SB3's tools that compare it with an evaluation environment (``EvalCallback``'s type check and
        its sync of ``VecNormalize`` statistics, which walks both wrapper chains in step) find the chain they expect."""
        env = super().get_env()
        return env.venv if isinstance(env, VecFiniteGuard) else env

    def _default_features_kwargs(self) -> None:
        """The RBF grid where asked or declared by the environment, else standardised observations
        (:func:`~sb3_pip.common.env_defaults.default_features_kwargs`)."""
        self.policy_kwargs = default_features_kwargs(self.policy_kwargs, self.env)

    def _setup_model(self) -> None:
        """SB3's set-up; the policy learns the ``Dict`` space observations are flattened from, to take them in
        ``predict``, and the statistics of a ``VecNormalize`` to invert (:mod:`~sb3_pip.common.coordinates`)."""
        check_normalizer_position(self.env, type(self).__name__)
        self._choose_stepwise_n_step_buffer()
        with warnings.catch_warnings():
            if self.replay_buffer_kwargs.get("n_steps") == self.n_steps:
                # SB3 warns that n_steps is ignored whenever a replay_buffer_class is set (as here, and after every
                # load() of an n-step model), though the buffer's own n_steps are these
                warnings.filterwarnings("ignore", message=r"`n_steps=\d+` is ignored because a custom", category=UserWarning)
            super()._setup_model()
        self.policy.dict_observation_space = self.dict_observation_space  # type: ignore[union-attr]
        self._sync_coordinates()

    def _needs_each_steps_observation(self) -> bool:
        """Whether the critic's n-step minibatches must hold each step's next observation (the intrinsic reward's
        need; none in this base class)."""
        return False

    def _choose_stepwise_n_step_buffer(self) -> None:
        """With ``n_steps > 1``, SB3's choice of buffer and :meth:`_needs_each_steps_observation`, SB3 builds a
        :class:`~sb3_pip.common.n_step_buffer.StepwiseNStepReplayBuffer` (SB3's n-step samples, plus each step's next
        observation) with the n-step arguments SB3 gives its own; the class is saved with the model, so that
        ``load()`` builds it again. Elsewhere SB3's own buffer samples less per minibatch."""
        if (
            self.n_steps > 1
            and self.replay_buffer_class is None
            and isinstance(self.observation_space, spaces.Box)
            and self._needs_each_steps_observation()
        ):
            self.replay_buffer_class = StepwiseNStepReplayBuffer
            self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_steps": self.n_steps, "gamma": self.gamma}

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's; the policy then inverts the new environment's ``VecNormalize`` (if any)."""
        check_normalizer_position(env if isinstance(env, VecEnv) else None, type(self).__name__)  # before it is set
        super().set_env(env, force_reset)
        self._sync_coordinates()

    def _sync_coordinates(self) -> None:
        """The policy maps observations back through the statistics of the environment's ``VecNormalize`` (the
        identity without one); without an environment it keeps those it was saved with."""
        if self.env is not None and getattr(self, "policy", None) is not None:
            self.policy.obs_unnormalizer.sync(self._vec_normalize_env)  # type: ignore[union-attr]

    def save(
        self,
        path: str | os.PathLike | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """The model's file (:meth:`~sb3_pip.common.model_files.ModelFiles.save`), with the statistics of the
        environment's ``VecNormalize`` as they are now (those a ``VecNormalize.save`` beside it writes)."""
        self._sync_coordinates()
        super().save(path, exclude, include)

    def _sample_replay(self, batch_size: int) -> ReplayBufferSamples:
        """A minibatch of the replay buffer in the environment's own coordinates: the observations as stored (SB3 stores
        the environment's own), the rewards normalised where a ``VecNormalize`` normalises them."""
        normalizer = self._vec_normalize_env
        return self.replay_buffer.sample(batch_size, env=None if normalizer is None else RewardsOnly(normalizer))  # type: ignore[union-attr,arg-type]

    def _convert_train_freq(self) -> None:
        """SB3 trains per episode only with one env: see
        :func:`~sb3_pip.common.critic_arguments.convert_episode_train_freq`."""
        super()._convert_train_freq()
        convert_episode_train_freq(self)

    # --- collecting -----------------------------------------------------------------------------------------------

    def _setup_learn(self, *args: Any, **kwargs: Any) -> tuple[int, BaseCallback]:
        """SB3's, keeping ``learn()``'s ``total_timesteps`` (as SB3 returns it) and the environment's episode limit for
        the rollout budget."""
        total_timesteps, callback = super()._setup_learn(*args, **kwargs)
        self.rollout_budget.total_timesteps = total_timesteps
        self.rollout_budget.episode_limit = episode_step_limit(self.env)
        return total_timesteps, callback

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3's rollout; with an episode-based ``train_freq`` it also ends once ``learn()``'s ``total_timesteps`` are
        collected, where SB3 would go on to the end of the episode (forever in an environment whose episodes never
        end): the steps collected are trained on as a rollout of their own and ``learn()`` returns at its budget
        (:func:`~sb3_pip.common.rollout_budget.collect_within_budget`, which calls SB3's ``collect_rollouts`` one step
        at a time: SB3 has no hook to end a rollout early; in one call where the episodes' time limit ends the rollout
        before the budget). A ``train_freq`` in steps keeps SB3's rule (the last rollout is collected whole)."""
        budget = self.rollout_budget
        budget.rollout_steps = 0
        base = super().collect_rollouts
        if not budget.ends_rollouts(train_freq) or not budget.may_be_reached(self.num_timesteps, train_freq, env.num_envs):
            return base(env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval)

        def collect_step(step_callback: BaseCallback) -> RolloutReturn:
            return base(env, step_callback, ONE_STEP, replay_buffer, action_noise, learning_starts, log_interval)

        def budget_spent() -> bool:
            return self.num_timesteps >= budget.total_timesteps

        return collect_within_budget(collect_step, env, callback, train_freq, budget_spent)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's; an env whose last observation was non-finite (with ``skip_non_finite``, its step was left out) acts
        at random: the policy refuses to act on it, and the transition it starts is left out of the buffer as well.
        (SB3's ``_sample_action`` acts on ``_last_obs``; that env's row is zero while it runs.)"""
        last_obs = self._last_obs
        stuck = None
        if self.skip_non_finite and isinstance(last_obs, np.ndarray) and self.num_timesteps >= learning_starts:
            stuck = ~np.isfinite(last_obs.reshape(len(last_obs), -1).astype(np.float64)).all(axis=1)
        if stuck is None or not stuck.any():
            return super()._sample_action(learning_starts, action_noise, n_envs)
        self._last_obs = np.where(stuck.reshape(-1, *[1] * (last_obs.ndim - 1)), 0.0, last_obs).astype(last_obs.dtype)
        try:
            actions, buffer_actions = super()._sample_action(learning_starts, action_noise, n_envs)
        finally:
            self._last_obs = last_obs
        random_actions = np.stack([self.action_space.sample() for _ in range(int(stuck.sum()))])
        actions[stuck] = random_actions
        buffer_actions[stuck] = self.policy.scale_action(random_actions)
        return actions, buffer_actions

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's, after :meth:`_on_episodes_end` and the standardised features' statistics; a step the non-finite
        guard named raises a ``ValueError``, or with ``skip_non_finite`` is left out of the buffer."""
        if np.any(dones):
            self._on_episodes_end(np.asarray(dones, dtype=bool))
        self.rollout_budget.rollout_steps += 1
        problem = non_finite_problem(infos)
        if problem is not None:
            self._skip_non_finite(problem, len(dones))
            # SB3's bookkeeping (the next step starts from new_obs), with the step taken back out of the buffer: SB3
            # has no hook to keep a transition out
            with taken_back(replay_buffer):
                super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
            return
        # standardised observations learn their statistics from every observation collected, the environment's own
        own_obs = new_obs if self._vec_normalize_env is None else self._vec_normalize_env.get_original_obs()
        update_normalizers(self.policy, own_obs)  # type: ignore[arg-type]
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _on_episodes_end(self, dones: np.ndarray) -> None:
        """Called by :meth:`_store_transition` before anything else when an episode of some env has just ended.

        :param dones: ``(n_envs,)`` booleans, the envs whose episode ended
        """

    def _skip_non_finite(self, problem: str, n_envs: int) -> None:
        """Raise a ``ValueError`` for ``problem`` or, with ``skip_non_finite``, count the step's transitions as
        skipped (a warning on the 1st, 10th, 100th ... one)."""
        where = f"{problem} at step {self.num_timesteps}"
        if not self.skip_non_finite:
            raise ValueError(
                f"{type(self).__name__} got {where}: one such value in the replay buffer turns every weight of the "
                "critic (and the dynamics model) into NaN. Fix the environment (or wrap it, e.g. "
                "gymnasium.wrappers.TransformReward to clip rewards), or pass skip_non_finite=True to leave such "
                "transitions out."
            )
        before = self.non_finite_skipped
        self.non_finite_skipped += n_envs
        if any(before < 10**k <= self.non_finite_skipped for k in range(20)):
            warnings.warn(
                f"{type(self).__name__} left {self.non_finite_skipped} transition(s) with non-finite values out of the "
                f"replay buffer (skip_non_finite=True), the latest {where}; rollout/non_finite_skipped counts them.",
                RuntimeWarning,
                stacklevel=4,
            )

    def dump_logs(self) -> None:
        if self.skip_non_finite:
            self.logger.record("rollout/non_finite_skipped", self.non_finite_skipped)
        super().dump_logs()

    def _another_step_follows(self) -> bool:
        """After an environment step of ``learn()`` (e.g. in ``_on_step``): whether another one follows, in this rollout
        or in the next (a rollout in steps goes on until ``train_freq`` is collected, past ``total_timesteps`` if need
        be; one in episodes ends at ``total_timesteps``, see :meth:`collect_rollouts`)."""
        return self.rollout_budget.another_step_follows(self.num_timesteps, self.train_freq)  # type: ignore[arg-type]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rollout_budget", "phase_clock"]

    # --- learning -------------------------------------------------------------------------------------------------

    @property
    def _uses_target_network(self) -> bool:
        """Whether the critic bootstraps from a target copy (``tau < 1`` or ``target_update_interval > 1``)."""
        return self.tau < 1.0 or self.target_update_interval > 1

    def _bootstrap_critic(self, critic: nn.Module, critic_target: nn.Module) -> nn.Module:
        """The network of the TD(0) targets: the target copy, or the critic itself when there is none."""
        return critic_target if self._uses_target_network else critic

    def _update_target_network(self, critic: nn.Module, critic_target: nn.Module) -> None:
        """Polyak update of the target copy every ``target_update_interval`` gradient steps (when there is one)."""
        if self._uses_target_network and self._n_updates % self.target_update_interval == 0:
            polyak_update(critic.parameters(), critic_target.parameters(), self.tau)

    def learn(
        self: SelfValueCriticAlgorithm,
        total_timesteps: int = DEFAULT_TOTAL_TIMESTEPS,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfValueCriticAlgorithm:
        """Train for ``total_timesteps`` environment steps (default 10,000: 100 pendulum episodes); TensorBoard runs are
        named ``tb_log_name`` (default: the algorithm's name). It runs with ``torch_threads`` torch threads, callbacks
        included, and gives torch's setting back when it returns."""
        if reset_num_timesteps:
            self.phase_clock.reset()
        with torch_threads(self.torch_threads):  # not the decorator: learn() keeps its own defaults for SB3's tools
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )

    @with_torch_threads
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``, run with ``torch_threads`` torch threads (torch's setting is given back after). A model
        trained on ``Dict`` observations takes them as that environment gives them (see
        ``ValueCriticPolicy.obs_to_tensor``); observations normalised by the environment's ``VecNormalize`` are mapped
        back through its current statistics (without an environment, through those the model was saved with). The
        training rollouts act through here too (SB3's ``_sample_action``), so each action takes the statistics that
        normalised its observation."""
        self._sync_coordinates()
        return super().predict(observation, state, episode_start, deterministic)
