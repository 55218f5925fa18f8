"""PIP: Planning-Integrated Policy (Wulur, Weber & Wermter, IJCNN 2021) as a Stable-Baselines3 algorithm."""

from __future__ import annotations

import os
import time
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from torch import nn

from sb3_pip.common.checks import check_bool, check_kwargs, check_real
from sb3_pip.common.coordinates import check_perfect_model_coordinates, env_hint
from sb3_pip.common.dynamics import DYNAMICS_CHOICES, LEARNED_DYNAMICS, DeltaDynamics, FitSchedule, make_dynamics
from sb3_pip.common.off_policy import ValueCriticAlgorithm, env_attr
from sb3_pip.common.value_critic import td0_critic_step
from sb3_pip.common.world_model import FitContext, WorldModel, split_dynamics_kwargs
from sb3_pip.common.world_model.dynamics import FIT_SETTINGS, reject_renamed_arguments
from sb3_pip.pip.policies import MlpPolicy, PIPPolicy


class PIP(ValueCriticAlgorithm):
    """
    Planning-Integrated Policy (PIP): a planner (local-best particle swarm optimisation by default) plans action
    sequences through a dynamics model, scores them with a learned state-value critic ``V(s)`` summed over the
    predicted states, and executes the first action of the best plan, replanning at every step for every env of the
    VecEnv in one batched tensor operation. The critic learns by TD(0) from a replay buffer.

    Paper: "Planning-integrated Policy for Efficient Reinforcement Learning in Sparse-reward Environments",
    C. Wulur, C. Weber, S. Wermter, IJCNN 2021. Original code: https://github.com/ctoto93/pip

    Defaults (chosen by measurement, see the docs' PIP page): the critic reads the environment's RBF grid where it
    declares one, else standardised observations (``Dict`` observations of ``Box`` entries are flattened first); a
    256-256 critic, one update per environment step at each episode's end; PSO with 50 particles, 3 iterations and
    plans of 5 steps (``policy_kwargs=dict(planner_kwargs=...)``); a learned dynamics model fitted on the
    ``learning_starts`` random steps, then online (``dynamics_kwargs``). Every model of the environment is a part of
    one :class:`~sb3_pip.common.world_model.WorldModel` (``policy.world_model``), fitted once per update after the
    critic and saved with the policy.

    :param policy: the policy (``"MlpPolicy"`` or :class:`PIPPolicy`); an environment id given here with no ``env``
        is taken as the environment (``PIP("SparsePendulum-v0")``)
    :param env: the environment (or its registered id)
    :param learning_rate: critic learning rate (a constant or a schedule of the remaining progress)
    :param buffer_size: replay buffer size
    :param learning_starts: random-action steps before planning starts; the learned dynamics model is fitted on them
    :param batch_size: minibatch size of the critic updates
    :param tau: soft-update coefficient of the critic's target network; with ``tau=1`` and
        ``target_update_interval=1`` (the defaults) the critic bootstraps from itself
    :param gamma: discount factor
    :param train_freq: update the critic every ``train_freq`` steps, or ``(n, "episode")`` (default: each episode;
        ``learn()`` stops at ``total_timesteps`` inside an episode and trains on its steps so far)
    :param gradient_steps: critic gradient steps per update (``-1``: as many as environment steps collected)
    :param target_update_interval: update the target network every this many gradient steps
    :param dynamics_model: ``"learned"`` (an MLP), ``"ensemble"`` (``n_members`` MLPs batched as one module, each fitted
        on its own bootstrap resample; see ``ensemble_aggregation`` of :class:`PIPPolicy`), ``"perfect"`` (the
        environment's ``transition``), a file written by :meth:`save_dynamics`, or a ``torch.nn.Module`` honouring the
        contract of :mod:`sb3_pip.common.dynamics.base` (trained when it defines ``loss``)
    :param dynamics_kwargs: the dynamics model's settings, in one dict (as SB3's ``replay_buffer_kwargs``). Its fit:
        ``learning_rate`` (1e-3), ``epochs`` of the first fit on the random-exploration data (50), ``batch_size`` (256),
        ``validation_fraction`` held out of every fit, for ``train/dynamics_val_loss`` and early stopping (0.1),
        ``train_freq``: environment steps between online updates (100; ``0``: frozen after the first fit, as in the
        paper), ``gradient_steps``: most gradient steps of an online update, per update due (100), ``patience``:
        validation checks without improvement that end an online update (5), ``validation_interval``: gradient steps
        between those checks (10). Any other key goes to the learned model's class
        (:class:`~sb3_pip.common.dynamics.LearnedDynamics`, :class:`~sb3_pip.common.dynamics.EnsembleDynamics`:
        ``net_arch``, ``n_members`` ...); ``angle_pairs`` defaults to the environment's ``observation_angle_pairs``
        (predictions kept on the unit circle)
    :param reward_model: learn a reward model ``r_hat(s, a, s')`` with the critic (``train/reward_loss``) and score plans
        as ``sum_{n<N} gamma^n r_hat_n + gamma^N V(s_N)`` (TD-MPC, LOOP) instead of the sum of ``V``
    :param reward_model_kwargs: keyword arguments of :class:`~sb3_pip.common.world_model.reward.RewardModel`
    :param intrinsic_reward: weight ``>= 0`` of an intrinsic reward for exploring: the critic learns each transition's
        reward plus this times the novelty of its next observation (random network distillation,
        :class:`~sb3_pip.common.world_model.novelty.RNDNovelty`, about 1 on familiar states, at most 5), so the values of
        unexplored states rise and plans head there; the reward model learns the environment's rewards only. With
        ``n_steps > 1`` the novelty after each of the n steps is added with that step's discount. ``0``: off
    :param intrinsic_reward_kwargs: keyword arguments of :class:`~sb3_pip.common.world_model.novelty.RNDNovelty`,
        and ``fade_half_life``: once the critic learned from a positive reward, the intrinsic reward's weight halves
        every this many critic minibatches (``train/intrinsic_weight``; default: it never fades)
    :param termination_model: learn which states end an episode (a fall, a goal; not a time limit) and the reward of
        that last step, from the terminations in the replay buffer (``train/termination_loss``), and score plans as if
        nothing follows such a state (:class:`~sb3_pip.common.world_model.termination.TerminationPart`). It does
        nothing until the first termination, so runs on tasks that only time out are the same without it. With
        ``n_steps > 1`` the last step's reward it learns is the n-step return of the transitions that end episodes
    :param policy_prior: learn an actor ``pi(s)`` whose plan (unrolled closed-loop through the dynamics model) every
        search tries beside its own candidates; it learns with the critic, one step per critic minibatch, to maximise
        the planner's score of that plan, through the gradient of the dynamics model and the critic
        (``train/policy_prior_score``; :class:`~sb3_pip.common.world_model.policy_prior.PolicyPriorPart`). Needs a
        learned dynamics model. ``False`` (default): off
    :param policy_prior_kwargs: keyword arguments of
        :class:`~sb3_pip.common.world_model.policy_prior.PolicyPriorPart` (``learning_rate``, ``net_arch``,
        ``n_proposals``, ``proposal_noise``)
    :param action_noise: optional extra noise on the planned actions (exploration comes from the planner)
    :param replay_buffer_class: replay buffer class (``None``: SB3's ``ReplayBuffer``)
    :param replay_buffer_kwargs: its keyword arguments
    :param optimize_memory_usage: SB3's memory-efficient replay buffer (not with a learned dynamics model)
    :param n_steps: n-step returns for the critic (1: TD(0))
    :param skip_non_finite: a NaN or infinite observation, reward or action raises a ``ValueError`` as it enters the
        replay buffer (``False``), or its step is left out with a warning and counted in ``rollout/non_finite_skipped``
        (an env whose observation was non-finite then takes a random action)
    :param torch_threads: torch threads while ``learn()`` and ``predict()`` run, torch's setting given back after (1:
        fastest for these small networks on a CPU); ``None`` leaves torch's setting alone
    :param policy_kwargs: keyword arguments of :class:`PIPPolicy` (``net_arch``, ``planner_class``,
        ``planner_kwargs``, ``ensemble_aggregation`` ...)
    :param stats_window_size: window of the rollout statistics
    :param tensorboard_log: TensorBoard log folder (runs are named ``PIP_<n>``)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param _init_setup_model: build the networks at construction
    """

    # Dict observations are flattened by PIP itself, so SB3's advice to use MultiInputPolicy leads to the same policy
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "MultiInputPolicy": MlpPolicy}
    policy: PIPPolicy

    def __init__(
        self,
        policy: str | type[PIPPolicy] = "MlpPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 256,
        tau: float = 1.0,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = (1, "episode"),
        gradient_steps: int = -1,
        target_update_interval: int = 1,
        dynamics_model: str | nn.Module = "learned",
        dynamics_kwargs: dict[str, Any] | None = None,
        reward_model: bool = False,
        reward_model_kwargs: dict[str, Any] | None = None,
        intrinsic_reward: float = 0.0,
        intrinsic_reward_kwargs: dict[str, Any] | None = None,
        termination_model: bool = True,
        policy_prior: bool = False,
        policy_prior_kwargs: dict[str, Any] | None = None,
        action_noise: ActionNoise | None = None,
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
        **renamed: Any,  # only to name the new spelling of an earlier argument: every other name is a TypeError
    ) -> None:
        reject_renamed_arguments(type(self).__name__, renamed)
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
            action_noise=action_noise,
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
        self.dynamics_model = dynamics_model
        self.dynamics_kwargs = check_kwargs(dynamics_kwargs, "dynamics_kwargs")
        self.reward_model = reward_model
        self.reward_model_kwargs = check_kwargs(reward_model_kwargs, "reward_model_kwargs")
        self.intrinsic_reward = intrinsic_reward
        self.intrinsic_reward_kwargs = check_kwargs(intrinsic_reward_kwargs, "intrinsic_reward_kwargs")
        self.termination_model = termination_model
        self.policy_prior = policy_prior
        self.policy_prior_kwargs = check_kwargs(policy_prior_kwargs, "policy_prior_kwargs")
        self._env_id: str | None = getattr(env_attr(self.env, "spec"), "id", None)
        if _init_setup_model:
            if self._dynamics_is_learned() and isinstance(learning_starts, int) and learning_starts < 2:
                raise ValueError(
                    f"learning_starts={learning_starts} leaves no random-exploration data to pretrain the learned "
                    "dynamics model: set learning_starts >= 2 (e.g. 1000), load a pretrained model "
                    "(dynamics_model='path/to/dynamics.pt'), or use dynamics_model='perfect'."
                )
            self._setup_model()

    # --- construction ---------------------------------------------------------------------------------------------

    def _dynamics_is_learned(self) -> bool:
        return isinstance(self.dynamics_model, str) and self.dynamics_model in LEARNED_DYNAMICS

    @property
    def world_model(self) -> WorldModel:
        """Every model of the environment PIP plans with (``policy.world_model``)."""
        return self.policy.planning_model

    def _check_arguments(self) -> None:
        self._check_critic_arguments()
        if self._dynamics_is_learned() and self.optimize_memory_usage:
            raise ValueError(
                "optimize_memory_usage=True does not keep next observations at episode ends, which the learned "
                "dynamics model is fitted on: set optimize_memory_usage=False."
            )
        if check_bool(self.reward_model, "reward_model"):
            hint = ": with reward_model=True it is also the planner's discount, in (0, 1], e.g. 0.95"
            check_real(self.gamma, "gamma", 0.0, 1.0, low_open=True, hint=hint)
        if self.action_noise is not None and not isinstance(self.action_noise, ActionNoise):
            raise ValueError(
                f"action_noise must be None or an ActionNoise (e.g. NormalActionNoise), got {self.action_noise!r}: PIP "
                "explores through its planner; extra noise is optional."
            )
        check_real(self.intrinsic_reward, "intrinsic_reward", 0.0, hint=": e.g. 1.0, or 0 for none")
        check_bool(self.termination_model, "termination_model")
        if check_bool(self.policy_prior, "policy_prior") and self.dynamics_model == "perfect":
            raise ValueError(
                "policy_prior=True learns through the dynamics model's gradient, and the environment's perfect model "
                "has none: use dynamics_model='learned' or 'ensemble', or set policy_prior=False."
            )
        if self.reward_model and self.n_steps > 1:
            raise ValueError(
                f"reward_model=True works on one-step transitions, but with n_steps={self.n_steps} the replay samples "
                "hold n-step returns: set n_steps=1."
            )

    def _needs_each_steps_observation(self) -> bool:
        """The intrinsic reward adds the novelty after each of the n steps."""
        return self.intrinsic_reward > 0

    def _make_dynamics(self, model_kwargs: dict[str, Any]) -> nn.Module:
        """The dynamics model (:func:`~sb3_pip.common.dynamics.make_dynamics`); a model file's kind and arguments
        become ``dynamics_model`` and ``dynamics_kwargs`` (its weights now travel in the policy)."""
        env = self.env
        if self.dynamics_model == "perfect":
            check_perfect_model_coordinates(env)  # the env's transition maps its own observations and actions
        if env is None and self.dynamics_model == "perfect" and self._env_id is not None:  # load() without env=
            env = gym.make(self._env_id)
        model = make_dynamics(self.dynamics_model, self.observation_space, self.action_space, model_kwargs, env)
        if isinstance(self.dynamics_model, str) and self.dynamics_model not in DYNAMICS_CHOICES:
            fit = {name: value for name, value in self.dynamics_kwargs.items() if name in FIT_SETTINGS}
            constructor = model.constructor_kwargs()
            self.dynamics_kwargs = {
                **fit,
                **{k: v for k, v in constructor.items() if k not in ("observation_space", "action_space")},
            }
            self.dynamics_model = model.kind
        return model

    def _make_world_model(self, dynamics: nn.Module, learning_rate: float, schedule: FitSchedule) -> WorldModel:
        """The world model: the dynamics part, then a reward model, a novelty part, a termination model and a policy
        prior where PIP's arguments ask for them (the reward model's optimizer is the critic's kind, on the critic's
        learning-rate schedule)."""
        parts: dict[str, dict[str, Any]] = {"dynamics": dict(model=dynamics, learning_rate=learning_rate, schedule=schedule)}
        if self.reward_model:
            optimizer = {"optimizer_class": self.policy.optimizer_class, "optimizer_kwargs": self.policy.optimizer_kwargs}
            parts["reward_model"] = dict(discount=self.gamma, learning_rate=self.lr_schedule(1), **optimizer)
            parts["reward_model"].update(self.reward_model_kwargs)
        if self.intrinsic_reward > 0:
            parts["novelty"] = dict(weight=self.intrinsic_reward, **self.intrinsic_reward_kwargs)
        if self.termination_model:
            parts["termination"] = {}
        if self.policy_prior:
            parts["policy_prior"] = dict(self.policy_prior_kwargs)
        return WorldModel.build(self.observation_space, self.action_space, parts).to(self.device)  # type: ignore[arg-type]

    def _setup_model(self) -> None:
        self._check_arguments()
        learning_rate, schedule, model_kwargs = split_dynamics_kwargs(self.dynamics_kwargs)
        self._default_features_kwargs()
        if self._dynamics_is_learned() and "angle_pairs" not in model_kwargs:
            # the environment's angle-like observation pairs stay on their circle (stored, so saved)
            hint = "pairs of (cos, sin) observation indices kept on the unit circle: dynamics_kwargs=dict(angle_pairs=...)"
            pairs = env_hint(self.env, "observation_angle_pairs", hint)
            if pairs is not None:
                model_kwargs["angle_pairs"] = self.dynamics_kwargs["angle_pairs"] = tuple((int(c), int(s)) for c, s in pairs)
        self.set_random_seed(self.seed)  # the dynamics model's weights, then the critic's (SB3 seeds again)
        dynamics = self._make_dynamics(model_kwargs)
        super()._setup_model()
        self.policy.set_world_model(self._make_world_model(dynamics, learning_rate, schedule))
        self.policy.update_progress(self._current_progress_remaining)

    # --- acting ---------------------------------------------------------------------------------------------------

    def _setup_learn(self, *args: Any, **kwargs: Any) -> tuple[int, BaseCallback]:
        total_timesteps, callback = super()._setup_learn(*args, **kwargs)
        self._maybe_pretrain_dynamics(self.num_timesteps < total_timesteps)  # a run resumed after learning_starts
        return total_timesteps, callback

    def _on_step(self) -> None:
        self._maybe_pretrain_dynamics(self._another_step_follows())

    def _maybe_pretrain_dynamics(self, step_follows: bool) -> None:
        """The first fit of a trainable model: once ``learning_starts`` random steps are in, before a planned step."""
        model_due = not self.world_model.dynamics.is_fitted
        if model_due and step_follows and self.num_timesteps >= self.learning_starts:
            self.pretrain_dynamics()

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        self.policy.update_progress(self._current_progress_remaining)
        start = time.perf_counter()
        actions = super()._sample_action(learning_starts, action_noise, n_envs)
        elapsed = time.perf_counter() - start
        self.phase_clock.add("planning", elapsed)
        self.policy.record_planning(self.logger, elapsed, n_envs)
        return actions

    def _on_episodes_end(self, dones: np.ndarray) -> None:
        self.policy.planner.reset(dones)  # a new episode makes the warm-start memory of that env meaningless

    # --- learning -------------------------------------------------------------------------------------------------

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        self.policy.set_training_mode(True)
        world_model = self.world_model
        self._update_learning_rate([self.policy.optimizer, *world_model.scheduled_optimizers()])
        critic, critic_target = self.policy.critic, self.policy.critic_target
        target = self._bootstrap_critic(critic, critic_target)
        losses, batches, clock = [], [], self.phase_clock
        for _ in range(gradient_steps):
            self._n_updates += 1
            replay_data = self._sample_replay(batch_size)
            batches.append(replay_data)
            # The minibatch as the world model shapes it: the intrinsic reward of its novelty part, when there is one
            critic_data = world_model.shape_batch(replay_data, clock)
            with clock.phase("critic"):
                # Critic: one TD(0) step on (r + gamma (1 - done) V_target(s') - V(s))^2
                losses.append(td0_critic_step(critic, target, self.policy.optimizer, critic_data, self.gamma)[0])
                # Target network: Polyak update every target_update_interval steps (when there is one)
                self._update_target_network(critic, critic_target)
        self.policy.set_training_mode(False)

        # World model: a reward model learns from the same minibatches, the dynamics model from the replay buffer
        # (an online update, when one is due)
        context = FitContext(self.num_timesteps, self.logger, policy_scores=self.policy.policy_scores)
        world_model.update(self.replay_buffer, batches, context, clock)  # type: ignore[arg-type]
        clock.record(self.logger)

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if losses:
            self.logger.record("train/critic_loss", float(np.mean(losses)))

    def pretrain_dynamics(self) -> dict[str, float]:
        """Fit the learned dynamics model on everything in the replay buffer (the random-exploration data)."""
        context = FitContext(self.num_timesteps, self.logger, self.seed, self.verbose)
        return self.world_model.pretrain(self.replay_buffer, context, self.phase_clock)  # type: ignore[arg-type]

    def save_dynamics(self, path: str | os.PathLike) -> None:
        """Save the learned dynamics model (single or ensemble) alone, to reuse it in other runs
        (``PIP(..., dynamics_model=path)``)."""
        if not isinstance(self.policy.dynamics, DeltaDynamics):
            raise ValueError(f"Only a learned dynamics model can be saved, this one is {type(self.policy.dynamics).__name__}.")
        self.policy.dynamics.save(path)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        # the world model's weights are in the policy's state dict, its optimizers one group
        return ["policy", "policy.optimizer", "policy.world_model.optimizer_group"], []
