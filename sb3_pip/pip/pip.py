"""PIP: Planning-Integrated Policy (Wulur, Weber & Wermter, IJCNN 2021) as a Stable-Baselines3 algorithm."""

from __future__ import annotations

import os
import time
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import polyak_update
from torch import nn

from sb3_pip.common.dynamics import (
    DYNAMICS_CHOICES,
    LEARNED_DYNAMICS,
    DeltaDynamics,
    PerfectDynamics,
    check_dynamics_module,
    get_dynamics_class,
    get_env_transition,
    load_dynamics,
)
from sb3_pip.common.off_policy import convert_episode_train_freq, default_rbf_features_kwargs, split_policy_and_env
from sb3_pip.common.value_critic import td0_critic_loss
from sb3_pip.pip.policies import MlpPolicy, PIPPolicy

SelfPIP = TypeVar("SelfPIP", bound="PIP")

DEFAULT_TOTAL_TIMESTEPS = 10_000


class PIP(OffPolicyAlgorithm):
    """
    Planning-Integrated Policy (PIP): a planner (local-best particle swarm optimisation by default) plans action
    sequences through a dynamics model, scores them with a learned state-value critic ``V(s)`` summed over the
    predicted states, and executes the first action of the best plan, replanning at every step for every env of the
    VecEnv in one batched tensor operation. The critic learns by TD(0) from a replay buffer.

    Paper: "Planning-integrated Policy for Efficient Reinforcement Learning in Sparse-reward Environments",
    C. Wulur, C. Weber, S. Wermter, IJCNN 2021. Original code: https://github.com/ctoto93/pip

    The defaults are the settings measured best on SparsePendulum-v0 by ``benchmarks/sample_efficiency.py``
    (docs/results.md): the paper's pendulum settings (Table I: RBF features, Adam 1e-3, batch 256, gamma 0.95,
    replay 1e6, PSO with 50 particles, 3 iterations, c1 = c2 = 1.4, w = 0.7, 20 neighbours, plan length 5) except a
    256-256 critic (Table I: 1024-512-256) and one critic update per environment step, made at the end of each
    episode (``gradient_steps=-1``; Table I: one update per episode). The dynamics model is pretrained on the
    ``learning_starts`` random-exploration steps and then frozen. The paper's exact settings are the bundled rl-zoo
    configuration ``pip_paper.yml`` (``gradient_steps=1``, ``policy_kwargs=dict(net_arch=[1024, 512, 256])``).
    Planner settings go through ``policy_kwargs=dict(planner_kwargs=dict(...))``, the critic's through
    ``policy_kwargs=dict(net_arch=...)``.

    :param policy: the policy (``"MlpPolicy"`` or :class:`PIPPolicy`); an environment id given here with no ``env``
        is taken as the environment (``PIP("SparsePendulum-v0")``)
    :param env: the environment (or its registered id)
    :param learning_rate: critic learning rate (a constant or a schedule of the remaining progress)
    :param buffer_size: replay buffer size
    :param learning_starts: random-action steps before planning starts; the learned dynamics model is fitted on them
    :param batch_size: minibatch size of the critic updates
    :param tau: soft-update coefficient of the critic's target network; with ``tau=1`` and
        ``target_update_interval=1`` (the default, the paper's) the critic bootstraps from itself
    :param gamma: discount factor
    :param train_freq: update the critic every ``train_freq`` steps, or ``(n, "episode")`` (default: each episode)
    :param gradient_steps: critic gradient steps per update (``-1``: as many as environment steps collected)
    :param target_update_interval: update the target network every this many gradient steps
    :param dynamics_model: ``"learned"`` (an MLP pretrained from random exploration), ``"ensemble"`` (``n_members``
        such MLPs batched as one module, :class:`~sb3_pip.common.ensemble.EnsembleDynamics`, each fitted on its own
        bootstrap resample; the planner aggregates their values, see ``ensemble_aggregation`` of :class:`PIPPolicy`),
        ``"perfect"`` (the environment's ``transition``), a path to a file written by :meth:`save_dynamics` (a
        pretrained model, fine-tuned or frozen as the other settings say), or any ``torch.nn.Module`` mapping
        ``(obs, action)`` batches to next observations
    :param dynamics_kwargs: keyword arguments of :class:`~sb3_pip.common.dynamics.LearnedDynamics` or
        :class:`~sb3_pip.common.ensemble.EnsembleDynamics` (``net_arch``, ``activation_fn``,
        ``clip_to_observation_space``, ``angle_pairs``; ``n_members`` for the ensemble). ``angle_pairs`` defaults to
        the environment's ``observation_angle_pairs`` attribute (SparsePendulum: ``((0, 1),)``, its cos and sin),
        whose predictions are then kept on the unit circle
    :param dynamics_learning_rate: learning rate of the dynamics model
    :param dynamics_epochs: epochs of the pretraining fit on the random-exploration data
    :param dynamics_batch_size: minibatch size of the dynamics fit and online updates
    :param dynamics_validation_fraction: share of the transitions held out of the dynamics fits (a fixed, evenly
        spread set of replay-buffer positions, never trained on): reported as ``train/dynamics_val_loss`` and, online,
        used for early stopping
    :param dynamics_train_freq: keep training the learned model online every this many environment steps (``0``:
        frozen after pretraining, as in the paper); each update fits on the whole replay buffer minus the held-out
        split, with early stopping
    :param dynamics_gradient_steps: most gradient steps of each online dynamics update (times the number of updates
        due, if several are)
    :param dynamics_patience: an online dynamics update stops when the validation loss has not improved for this many
        checks, and keeps the best-validation weights
    :param dynamics_validation_interval: gradient steps between two validation checks of an online dynamics update
        (the loss is also checked before the first step and after the last)
    :param reward_model: learn a reward model ``r_hat(s, a, s')`` from the replay buffer alongside the critic (same
        minibatches and learning rate, logged as ``train/reward_loss``) and score plans as
        ``sum_{n<N} gamma^n r_hat_n + gamma^N V(s_N)`` (TD-MPC, LOOP) instead of the paper's sum of ``V`` over the
        predicted states; the planner's ``discount`` is then ``gamma``
    :param reward_model_kwargs: keyword arguments of :class:`~sb3_pip.common.reward_model.RewardModel` (``net_arch``,
        ``activation_fn``)
    :param action_noise: optional extra Gaussian/OU noise on the planned actions (exploration comes from the planner)
    :param replay_buffer_class: replay buffer class (``None``: SB3's ``ReplayBuffer``)
    :param replay_buffer_kwargs: its keyword arguments
    :param optimize_memory_usage: SB3's memory-efficient replay buffer (not with a learned dynamics model)
    :param n_steps: n-step returns for the critic (1: TD(0), the paper's)
    :param policy_kwargs: keyword arguments of the policy (``net_arch``, ``features_extractor_kwargs``,
        ``planner_class``, ``planner_kwargs``, ``planner_seed``; with ``dynamics_model="ensemble"``:
        ``ensemble_aggregation`` = ``"mean"`` (default), ``"min"`` or ``"mean_std"`` and ``disagreement_penalty`` ...)
    :param stats_window_size: window of the rollout statistics
    :param tensorboard_log: TensorBoard log folder (runs are named ``PIP_<n>``)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param _init_setup_model: build the networks at construction
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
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
        dynamics_learning_rate: float = 1e-3,
        dynamics_epochs: int = 50,
        dynamics_batch_size: int = 256,
        dynamics_validation_fraction: float = 0.1,
        dynamics_train_freq: int = 0,
        dynamics_gradient_steps: int = 1,
        dynamics_patience: int = 5,
        dynamics_validation_interval: int = 10,
        reward_model: bool = False,
        reward_model_kwargs: dict[str, Any] | None = None,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        policy, env = split_policy_and_env("PIP", policy, env, self.policy_aliases, _init_setup_model)
        super().__init__(
            policy,
            env,  # type: ignore[arg-type]
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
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
            seed=seed,
            sde_support=False,
            support_multi_env=True,
            supported_action_spaces=None,  # checked below with a ValueError
        )
        self.target_update_interval = target_update_interval
        self.dynamics_model = dynamics_model
        self.dynamics_kwargs = dict(dynamics_kwargs or {})
        self.dynamics_learning_rate = dynamics_learning_rate
        self.dynamics_epochs = dynamics_epochs
        self.dynamics_batch_size = dynamics_batch_size
        self.dynamics_validation_fraction = dynamics_validation_fraction
        self.dynamics_train_freq = dynamics_train_freq
        self.dynamics_gradient_steps = dynamics_gradient_steps
        self.dynamics_patience = dynamics_patience
        self.dynamics_validation_interval = dynamics_validation_interval
        self.reward_model = reward_model
        self.reward_model_kwargs = dict(reward_model_kwargs or {})
        self._last_dynamics_update = 0
        self._env_id: str | None = self._find_env_id()
        if _init_setup_model:
            if self._dynamics_is_learned() and learning_starts < 2:
                raise ValueError(
                    f"learning_starts={learning_starts} leaves no random-exploration data to pretrain the learned "
                    "dynamics model: set learning_starts >= 2 (e.g. 1000), load a pretrained model "
                    "(dynamics_model='path/to/dynamics.pt'), or use dynamics_model='perfect'."
                )
            self._setup_model()

    # --- construction ---------------------------------------------------------------------------------------------

    @staticmethod
    def _import_env_packages() -> None:
        import sparse_envs  # noqa: F401  (registers SparsePendulum-v0 and ContinuousGridWorld-v0)

    def _find_env_id(self) -> str | None:
        if self.env is None:
            return None
        try:
            spec = self.env.get_attr("spec", indices=[0])[0]
        except AttributeError:
            return None
        return getattr(spec, "id", None)

    def _dynamics_is_learned(self) -> bool:
        return isinstance(self.dynamics_model, str) and self.dynamics_model in LEARNED_DYNAMICS

    def _check_arguments(self) -> None:
        if not isinstance(self.action_space, spaces.Box) or len(self.action_space.shape) != 1:
            raise ValueError(f"PIP needs a 1-D Box action space, got {self.action_space}: PIP plans continuous actions.")
        if not isinstance(self.observation_space, spaces.Box) or len(self.observation_space.shape) != 1:
            raise ValueError(
                f"PIP needs a 1-D Box observation space, got {self.observation_space}: flatten it "
                "(gymnasium.wrappers.FlattenObservation) so the dynamics model and planner can handle it."
            )
        if isinstance(self.dynamics_model, str) and self.dynamics_model not in DYNAMICS_CHOICES:
            if not os.path.isfile(self.dynamics_model):
                raise ValueError(
                    f"dynamics_model={self.dynamics_model!r} is neither one of {DYNAMICS_CHOICES} nor an existing file: "
                    "pass 'learned', 'ensemble', 'perfect', a path written by PIP.save_dynamics(), or a torch.nn.Module."
                )
        elif not isinstance(self.dynamics_model, (str, nn.Module)):
            raise ValueError(
                f"dynamics_model must be 'learned', 'ensemble', 'perfect', a file path or a torch.nn.Module, "
                f"got {type(self.dynamics_model).__name__}."
            )
        if self._dynamics_is_learned() and self.optimize_memory_usage:
            raise ValueError(
                "optimize_memory_usage=True does not keep next observations at episode ends, which the learned "
                "dynamics model is fitted on: set optimize_memory_usage=False."
            )
        for name in (
            "dynamics_epochs",
            "dynamics_batch_size",
            "dynamics_gradient_steps",
            "dynamics_patience",
            "dynamics_validation_interval",
            "target_update_interval",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}.")
        if self.dynamics_train_freq < 0:
            raise ValueError(
                f"dynamics_train_freq must be >= 0 (0: frozen after pretraining), got {self.dynamics_train_freq}."
            )
        if not 0.0 <= self.dynamics_validation_fraction < 1.0:
            raise ValueError(f"dynamics_validation_fraction must be in [0, 1), got {self.dynamics_validation_fraction}.")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}.")
        if self.reward_model and self.n_steps > 1:
            raise ValueError(
                f"reward_model=True learns one-step rewards, but with n_steps={self.n_steps} the replay samples hold "
                "n-step returns: set n_steps=1."
            )

    def _make_dynamics(self) -> nn.Module:
        obs_space, act_space = self.observation_space, self.action_space
        assert isinstance(obs_space, spaces.Box) and isinstance(act_space, spaces.Box)
        if isinstance(self.dynamics_model, nn.Module):
            check_dynamics_module(self.dynamics_model, obs_space, act_space)
            return self.dynamics_model
        if self._dynamics_is_learned():
            model_class = get_dynamics_class(str(self.dynamics_model))
            try:
                return model_class(obs_space, act_space, **self.dynamics_kwargs)
            except TypeError as error:
                raise ValueError(
                    f"dynamics_kwargs={self.dynamics_kwargs} do not fit dynamics_model={self.dynamics_model!r} "
                    f"({model_class.__name__}): {error}. Pass only that class's keyword arguments."
                ) from error
        if self.dynamics_model == "perfect":
            if self.env is not None:
                return PerfectDynamics(get_env_transition(self.env))
            if self._env_id is None:
                raise ValueError('dynamics_model="perfect" needs the environment: pass env= to PIP.load().')
            self._import_env_packages()
            return PerfectDynamics(get_env_transition(gym.make(self._env_id)))
        # a file written by save_dynamics: from now on the model is "learned" (or "ensemble"), its weights live in the
        # policy
        model = load_dynamics(self.dynamics_model, device="cpu")
        if model.observation_space.shape != obs_space.shape or model.action_space.shape != act_space.shape:
            raise ValueError(
                f"The dynamics model in {self.dynamics_model!r} is for observations {model.observation_space.shape} and "
                f"actions {model.action_space.shape}, not {obs_space.shape} and {act_space.shape}: pass a matching file."
            )
        self.dynamics_kwargs = {
            k: v for k, v in model.constructor_kwargs().items() if k not in ("observation_space", "action_space")
        }
        self.dynamics_model = model.kind
        return model

    def _default_dynamics_kwargs(self) -> None:
        """Keep the environment's angle-like observation pairs on their circle (its ``observation_angle_pairs``
        attribute) unless ``dynamics_kwargs`` gives ``angle_pairs``. Stored in ``dynamics_kwargs``, so saved."""
        if not self._dynamics_is_learned() or "angle_pairs" in self.dynamics_kwargs or self.env is None:
            return
        try:
            pairs = self.env.get_attr("observation_angle_pairs", indices=[0])[0]
        except AttributeError:
            return
        self.dynamics_kwargs["angle_pairs"] = tuple((int(c), int(s)) for c, s in pairs)

    def _default_features_kwargs(self) -> None:
        """Use the environment's suggested RBF grid (the paper's sizes for the sparse envs) unless one is given."""
        self.policy_kwargs = default_rbf_features_kwargs(self.policy_kwargs, self.env)

    def _setup_model(self) -> None:
        self._check_arguments()
        self._default_features_kwargs()
        self._default_dynamics_kwargs()
        self.set_random_seed(self.seed)
        dynamics = self._make_dynamics()
        user_policy_kwargs = self.policy_kwargs
        self.policy_kwargs = {
            "dynamics_learning_rate": self.dynamics_learning_rate,
            "reward_model": self.reward_model,
            "reward_model_kwargs": self.reward_model_kwargs,
            "gamma": self.gamma,
            **user_policy_kwargs,
        }
        self.policy_kwargs["dynamics_model"] = dynamics
        try:
            super()._setup_model()
        finally:
            self.policy_kwargs = user_policy_kwargs
        self.policy.update_progress(self._current_progress_remaining)

    def _convert_train_freq(self) -> None:
        """SB3 trains per episode only with one env: see :func:`~sb3_pip.common.off_policy.convert_episode_train_freq`."""
        super()._convert_train_freq()
        convert_episode_train_freq(self)

    # --- acting ---------------------------------------------------------------------------------------------------

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        if self.policy.dynamics_is_trainable and not bool(self.policy.dynamics.fitted):
            self.pretrain_dynamics()
        self.policy.update_progress(self._current_progress_remaining)
        start = time.perf_counter()
        actions = super()._sample_action(learning_starts, action_noise, n_envs)
        elapsed = time.perf_counter() - start
        plan = self.policy.last_plan
        if plan is not None:
            self.logger.record_mean("planner/best_value", plan.best_value.mean().item())
            self.logger.record_mean("planner/mean_value", plan.mean_value.mean().item())
        if self.policy.last_disagreement is not None:
            self.logger.record_mean("planner/disagreement", self.policy.last_disagreement.mean().item())
        self.logger.record_mean("planner/time_per_step_ms", 1000.0 * elapsed)
        self.logger.record_mean("planner/decisions_per_s", n_envs / max(elapsed, 1e-9))
        return actions

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if np.any(dones):
            self.policy.planner.reset(np.asarray(dones, dtype=bool))
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    # --- dynamics learning ----------------------------------------------------------------------------------------

    def _unscale_actions(self, actions: th.Tensor) -> th.Tensor:
        """Replay-buffer actions (scaled to [-1, 1] by SB3) back to the environment's units."""
        low = th.as_tensor(self.action_space.low, device=actions.device, dtype=actions.dtype)
        high = th.as_tensor(self.action_space.high, device=actions.device, dtype=actions.dtype)
        return low + 0.5 * (actions + 1.0) * (high - low)

    def _replay_transitions(self) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """All transitions in the replay buffer as ``(obs, action, next_obs)`` tensors (actions unscaled)."""
        buffer = self.replay_buffer
        assert buffer is not None
        size = buffer.buffer_size if buffer.full else buffer.pos
        obs = buffer.observations[:size].reshape(-1, buffer.obs_shape[0])
        next_obs = buffer.next_observations[:size].reshape(-1, buffer.obs_shape[0])
        actions = buffer.actions[:size].reshape(-1, buffer.action_dim)
        to = lambda array: th.as_tensor(array, dtype=th.float32, device=self.device)  # noqa: E731
        return to(obs), self._unscale_actions(to(actions)), to(next_obs)

    def pretrain_dynamics(self) -> dict[str, float]:
        """Fit the learned dynamics model on everything in the replay buffer (the random-exploration data)."""
        dynamics = self.policy.dynamics
        if not self.policy.dynamics_is_trainable:
            raise ValueError(f"The dynamics model ({type(dynamics).__name__}) has nothing to fit.")
        obs, actions, next_obs = self._replay_transitions()
        generator = th.Generator(device="cpu")
        generator.manual_seed(0 if self.seed is None else self.seed)
        assert self.policy.dynamics_optimizer is not None
        losses = dynamics.fit(
            obs,
            actions,
            next_obs,
            self.policy.dynamics_optimizer,
            n_epochs=self.dynamics_epochs,
            batch_size=self.dynamics_batch_size,
            validation_fraction=self.dynamics_validation_fraction,
            generator=generator,
        )
        self._last_dynamics_update = self.num_timesteps
        self.logger.record("train/dynamics_loss", losses["loss"])
        self.logger.record("train/dynamics_val_loss", losses["val_loss"])
        if self.verbose >= 1:
            print(
                f"PIP: dynamics model fitted on {len(obs)} transitions, loss {losses['loss']:.3g}, "
                f"validation loss {losses['val_loss']:.3g}"
            )
        return losses

    def _train_dynamics_online(self) -> dict[str, Any]:
        """One online update of the learned model on the replay buffer: up to ``dynamics_gradient_steps`` steps per
        update due, with the held-out split and early stopping (:meth:`DeltaDynamics.fit_early_stopping`)."""
        assert self.replay_buffer is not None and self.policy.dynamics_optimizer is not None
        n_due = (self.num_timesteps - self._last_dynamics_update) // self.dynamics_train_freq
        self._last_dynamics_update += n_due * self.dynamics_train_freq
        obs, actions, next_obs = self._replay_transitions()
        result = self.policy.dynamics.fit_early_stopping(
            obs,
            actions,
            next_obs,
            self.policy.dynamics_optimizer,
            max_steps=n_due * self.dynamics_gradient_steps,
            batch_size=self.dynamics_batch_size,
            validation_fraction=self.dynamics_validation_fraction,
            patience=self.dynamics_patience,
            check_interval=self.dynamics_validation_interval,
        )
        self.logger.record("train/dynamics_loss", result["loss"])
        self.logger.record("train/dynamics_val_loss", result["val_loss"])
        self.logger.record("train/dynamics_gradient_steps", result["n_steps"])
        return result

    # --- critic learning ------------------------------------------------------------------------------------------

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        self.policy.set_training_mode(True)
        reward_net, reward_optimizer = self.policy.reward_net, self.policy.reward_optimizer
        optimizers = [self.policy.optimizer] + ([reward_optimizer] if reward_optimizer is not None else [])
        self._update_learning_rate(optimizers)
        critic = self.policy.critic
        use_target = self.tau < 1.0 or self.target_update_interval > 1
        target = self.policy.critic_target if use_target else critic
        losses, reward_losses = [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            loss, _ = td0_critic_loss(critic, target, replay_data, self.gamma)
            self.policy.optimizer.zero_grad()
            loss.backward()
            self.policy.optimizer.step()
            losses.append(loss.item())
            if use_target and self._n_updates % self.target_update_interval == 0:
                polyak_update(critic.parameters(), self.policy.critic_target.parameters(), self.tau)
            if reward_net is not None and reward_optimizer is not None:
                actions = self._unscale_actions(replay_data.actions)
                reward_loss = reward_net.loss(
                    replay_data.observations, actions, replay_data.next_observations, replay_data.rewards
                )
                reward_optimizer.zero_grad()
                reward_loss.backward()
                reward_optimizer.step()
                reward_losses.append(reward_loss.item())
        self.policy.set_training_mode(False)

        if (
            self.dynamics_train_freq > 0
            and self.policy.dynamics_is_trainable
            and bool(getattr(self.policy.dynamics, "fitted", True))
            and self.num_timesteps - self._last_dynamics_update >= self.dynamics_train_freq
        ):
            self._train_dynamics_online()

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if losses:
            self.logger.record("train/critic_loss", float(np.mean(losses)))
        if reward_losses:
            self.logger.record("train/reward_loss", float(np.mean(reward_losses)))

    # --- public helpers -------------------------------------------------------------------------------------------

    def save_dynamics(self, path: str | os.PathLike) -> None:
        """Save the learned dynamics model (single or ensemble) alone, to reuse it in other runs
        (``PIP(..., dynamics_model=path)``)."""
        if not isinstance(self.policy.dynamics, DeltaDynamics):
            raise ValueError(f"Only a learned dynamics model can be saved, this one is {type(self.policy.dynamics).__name__}.")
        self.policy.dynamics.save(path)

    def learn(
        self: SelfPIP,
        total_timesteps: int = DEFAULT_TOTAL_TIMESTEPS,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "PIP",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfPIP:
        """Train for ``total_timesteps`` environment steps (default 10,000: 100 pendulum episodes)."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "policy.optimizer"]
        if self.policy.dynamics_optimizer is not None:
            state_dicts.append("policy.dynamics_optimizer")
        if self.policy.reward_optimizer is not None:
            state_dicts.append("policy.reward_optimizer")
        return state_dicts, []
