"""CACLA: Continuous Actor Critic Learning Automaton (van Hasselt & Wiering, 2007) as a Stable-Baselines3 algorithm."""

from __future__ import annotations

import math
import numbers
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import FloatSchedule, update_learning_rate
from stable_baselines3.td3.policies import Actor
from torch.nn import functional as F

from sb3_pip.cacla.policies import CACLAPolicy, MlpPolicy
from sb3_pip.common.checks import check_bool
from sb3_pip.common.off_policy import ValueCriticAlgorithm
from sb3_pip.common.value_critic import ValueCritic, optimizer_step, td0_critic_step


class CACLA(ValueCriticAlgorithm):
    """
    Continuous Actor Critic Learning Automaton (CACLA): a state-value critic ``V(s)`` learns by TD(0), and a
    deterministic actor is regressed (mean squared error) toward the executed action, but only on the transitions whose
    TD error ``delta = r + gamma (1 - done) V(s') - V(s)`` is positive, i.e. where the action turned out better than
    expected. Exploration is Gaussian noise on the actor's output.

    Paper: "Reinforcement Learning in Continuous Action Spaces", H. van Hasselt, M. A. Wiering, IEEE ADPRL 2007,
    https://doi.org/10.1109/ADPRL.2007.368199. Baseline of "Planning-integrated Policy for Efficient Reinforcement
    Learning in Sparse-reward Environments", C. Wulur, C. Weber, S. Wermter, IJCNN 2021, whose code (replay buffer,
    batch updates; https://github.com/ctoto93/pip, ``cacla.py``) this follows.

    As in that code, updates use minibatches from a replay buffer. Each gradient step computes the TD errors of the
    batch with the critic *before* that step's critic update (the paper's order: ``delta_t`` with the current ``V``,
    then the critic and actor updates), takes one critic step, then one actor step on the positive-TD samples (none
    if there is no such sample). With ``use_variance=True`` (CACLA+Var) a running variance of the TD errors is kept,
    ``var <- (1 - beta) var + beta delta^2`` over every sampled TD error in turn (starting from ``var = 1``), and a
    sample with ``delta > 0`` takes part in ``ceil(delta / sqrt(var))`` actor steps (``var`` from before the batch),
    capped at ``max_variance_updates``: actor step ``k`` regresses the samples that still have more than ``k`` updates.

    The defaults are the paper's pendulum settings (Table I): actor and critic 1024-512-256 over RBF features (actor
    tanh, critic relu), Adam 1e-3, batch 256, gamma 0.95, replay 1e6, one update at the end of each episode,
    exploration noise std 0.5 (torque units). For ContinuousGridWorld-v0 use
    ``net_arch=[64, 64, 32]`` and ``action_noise=0.01``.

    :param policy: the policy (``"MlpPolicy"`` or :class:`CACLAPolicy`); an environment id given here with no ``env``
        is taken as the environment (``CACLA("SparsePendulum-v0")``)
    :param env: the environment (or its registered id)
    :param learning_rate: critic learning rate (a constant or a schedule of the remaining progress); also the actor's
        unless ``actor_learning_rate`` is given
    :param actor_learning_rate: actor learning rate (a constant or a schedule; ``None``: ``learning_rate``)
    :param buffer_size: replay buffer size
    :param learning_starts: uniformly random actions for this many steps before the actor acts
    :param batch_size: minibatch size of the updates
    :param tau: soft-update coefficient of the critic's target network; with ``tau=1`` and
        ``target_update_interval=1`` (the default, the paper's) the critic bootstraps from itself
    :param gamma: discount factor
    :param train_freq: update every ``train_freq`` steps, or ``(n, "episode")`` (default: each episode; ``learn()``
        stops at ``total_timesteps`` inside an episode and trains on its steps so far; with several envs it becomes
        ``n`` times the time limit in steps and ``gradient_steps`` is multiplied by ``n_envs``)
    :param gradient_steps: gradient steps per update (``-1``: as many as environment steps collected)
    :param target_update_interval: update the critic's target network every this many gradient steps
    :param use_variance: CACLA+Var: repeat the actor update ``ceil(delta / sqrt(var))`` times for a positive TD error
    :param variance_beta: rate ``beta`` of the running TD-error variance of CACLA+Var, in ``(0, 1]``
    :param max_variance_updates: cap on the actor steps per gradient step in CACLA+Var (``None``: no cap, as in the
        paper; a near-zero variance with a sparse reward can otherwise ask for thousands)
    :param action_noise: exploration noise: a number is the standard deviation of Gaussian noise in the
        environment's action units (Table I: 0.5 for the pendulum, 0.01 for the grid world), converted to SB3's scaled
        action space ``[-1, 1]`` as ``std * 2 / (high - low)`` per dimension (a :class:`NormalActionNoise`); an
        :class:`~stable_baselines3.common.noise.ActionNoise` is used as given (in the scaled space, as for TD3);
        ``None`` or ``0`` means no noise. Noisy actions are clipped to the bounds
    :param replay_buffer_class: replay buffer class (``None``: SB3's ``ReplayBuffer``)
    :param replay_buffer_kwargs: its keyword arguments
    :param optimize_memory_usage: SB3's memory-efficient replay buffer
    :param n_steps: n-step returns for the critic and the TD errors (1: TD(0), the paper's)
    :param skip_non_finite: a NaN or infinite observation, reward or action raises a ``ValueError`` as it enters the
        replay buffer (``False``), or its step is left out with a warning and counted in ``rollout/non_finite_skipped``
        (an env whose observation was non-finite then takes a random action)
    :param torch_threads: torch threads while ``learn()`` and ``predict()`` run, torch's setting given back after (1:
        fastest for these small networks on a CPU); ``None`` leaves torch's setting alone
    :param policy_kwargs: keyword arguments of the policy (``net_arch``, ``activation_fn``, ``actor_activation_fn``,
        ``features_extractor_kwargs`` ...)
    :param stats_window_size: window of the rollout statistics
    :param tensorboard_log: TensorBoard log folder (runs are named ``CACLA_<n>``)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param _init_setup_model: build the networks at construction
    """

    # Dict observations are flattened by CACLA itself, so SB3's advice to use MultiInputPolicy leads to the same policy
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: CACLAPolicy
    actor: Actor
    critic: ValueCritic
    critic_target: ValueCritic

    def __init__(
        self,
        policy: str | type[CACLAPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 1e-3,
        actor_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 1.0,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = (1, "episode"),
        gradient_steps: int = 1,
        target_update_interval: int = 1,
        use_variance: bool = False,
        variance_beta: float = 0.001,
        max_variance_updates: int | None = 100,
        action_noise: ActionNoise | float | None = 0.5,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        skip_non_finite: bool = False,
        torch_threads: int | None = 1,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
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
            target_update_interval=target_update_interval,
            action_noise=None,  # set below: a number is converted to the scaled action space
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            n_steps=n_steps,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
            skip_non_finite=skip_non_finite,
            torch_threads=torch_threads,
        )
        self.action_noise = action_noise  # type: ignore[assignment]
        self.actor_learning_rate = actor_learning_rate
        self.use_variance = use_variance
        self.variance_beta = variance_beta
        self.max_variance_updates = max_variance_updates
        # Running variance of the TD errors (CACLA+Var), saved with the model.
        self.td_error_variance = 1.0
        if _init_setup_model:
            self._setup_model()

    # --- construction ---------------------------------------------------------------------------------------------

    def _check_arguments(self) -> None:
        self._check_critic_arguments()
        check_bool(self.use_variance, "use_variance", ": True is CACLA+Var")
        if not isinstance(self.variance_beta, numbers.Real) or not 0.0 < self.variance_beta <= 1.0:
            raise ValueError(f"variance_beta must be in (0, 1], got {self.variance_beta}.")
        if self.max_variance_updates is not None and (
            not isinstance(self.max_variance_updates, numbers.Integral) or self.max_variance_updates < 1
        ):
            raise ValueError(f"max_variance_updates must be None or an int >= 1, got {self.max_variance_updates}.")
        lr = self.actor_learning_rate
        if lr is not None and not callable(lr) and (not isinstance(lr, numbers.Real) or not lr > 0):
            raise ValueError(f"actor_learning_rate must be None, a number > 0 or a schedule, got {lr!r}.")

    def _make_action_noise(self, action_noise: ActionNoise | float | None) -> ActionNoise | None:
        """Gaussian noise of ``action_noise`` standard deviation in action units, in SB3's scaled space."""
        if action_noise is None or isinstance(action_noise, ActionNoise):
            return action_noise
        if isinstance(action_noise, bool) or not isinstance(action_noise, numbers.Real):
            raise ValueError(
                f"action_noise must be an ActionNoise, a standard deviation in action units or None, got {action_noise!r}."
            )
        if not math.isfinite(action_noise) or action_noise < 0:
            raise ValueError(f"action_noise (a standard deviation) must be finite and >= 0, got {action_noise}.")
        if action_noise == 0:
            return None
        assert isinstance(self.action_space, spaces.Box)
        half_range = (self.action_space.high.astype(np.float64) - self.action_space.low.astype(np.float64)) / 2
        return NormalActionNoise(mean=np.zeros_like(half_range), sigma=float(action_noise) / half_range)

    def _setup_model(self) -> None:
        self._check_arguments()
        self.action_noise = self._make_action_noise(self.action_noise)
        self._default_features_kwargs()
        self.actor_lr_schedule = FloatSchedule(
            self.learning_rate if self.actor_learning_rate is None else self.actor_learning_rate
        )
        user_policy_kwargs = self.policy_kwargs
        self.policy_kwargs = {**user_policy_kwargs, "actor_lr_schedule": self.actor_lr_schedule}
        try:
            super()._setup_model()
        finally:
            self.policy_kwargs = user_policy_kwargs
        self._create_aliases()

    def _create_aliases(self) -> None:
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    # --- learning -------------------------------------------------------------------------------------------------

    def _actor_update_counts(self, td_errors: th.Tensor) -> th.Tensor:
        """How many actor steps each sample takes part in: 1 where ``delta > 0`` (CACLA) or
        ``ceil(delta / sqrt(var))`` (CACLA+Var, which then updates ``var`` with the batch); 0 elsewhere."""
        positive = td_errors > 0
        if not self.use_variance:
            return positive.long()
        counts = th.ceil(td_errors / math.sqrt(max(self.td_error_variance, 1e-30)))  # floor: no division by zero
        if self.max_variance_updates is not None:
            counts = counts.clamp(max=self.max_variance_updates)
        counts = th.where(positive, counts, th.zeros_like(counts)).long()
        # var <- (1 - beta) var + beta delta_i^2 for each TD error in turn, in closed form
        beta, n = self.variance_beta, len(td_errors)
        squares = td_errors.detach().double().cpu().pow(2)
        weights = beta * (1.0 - beta) ** th.arange(n - 1, -1, -1, dtype=th.float64)
        self.td_error_variance = float((1.0 - beta) ** n * self.td_error_variance + (weights * squares).sum())
        return counts

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.critic.optimizer)
        actor_lr = self.actor_lr_schedule(self._current_progress_remaining)
        update_learning_rate(self.actor.optimizer, actor_lr)
        target = self._bootstrap_critic(self.critic, self.critic_target)

        critic_losses, actor_losses, positive_fractions = [], [], []
        actor_steps = 0
        for _ in range(gradient_steps):
            self._n_updates += 1
            replay_data = self._sample_replay(batch_size)

            # TD errors with the critic before its update (the paper's order), then the critic's TD(0) step
            with self.phase_clock.phase("critic"):
                critic_loss, td_errors = td0_critic_step(self.critic, target, self.critic.optimizer, replay_data, self.gamma)
                critic_losses.append(critic_loss)

            # Actor: regress pi(s) toward the executed (scaled) action where delta > 0
            with self.phase_clock.phase("actor"):
                counts = self._actor_update_counts(td_errors.squeeze(-1))
                positive_fractions.append((counts > 0).float().mean().item())
                for step in range(int(counts.max().item()) if len(counts) else 0):
                    selected = counts > step
                    actions = self.actor(replay_data.observations[selected])
                    actor_loss = F.mse_loss(actions, replay_data.actions[selected])
                    actor_losses.append(optimizer_step(self.actor.optimizer, actor_loss, "actor's loss"))
                    actor_steps += 1

            # Target network: Polyak update every target_update_interval steps (when there is one)
            with self.phase_clock.phase("critic"):
                self._update_target_network(self.critic, self.critic_target)
        self.policy.set_training_mode(False)
        self.phase_clock.record(self.logger)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/actor_learning_rate", actor_lr)
        self.logger.record("train/actor_updates", actor_steps)
        if critic_losses:
            self.logger.record("train/critic_loss", float(np.mean(critic_losses)))
            self.logger.record("train/positive_td_fraction", float(np.mean(positive_fractions)))
        if actor_losses:
            self.logger.record("train/actor_loss", float(np.mean(actor_losses)))
        if self.use_variance:
            self.logger.record("train/td_error_variance", self.td_error_variance)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor", "critic", "critic_target"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []
