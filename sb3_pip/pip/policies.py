"""PIPPolicy: the critic V(s), the dynamics model and the planner that plays the actor."""

from __future__ import annotations

import copy
import hashlib
import math
import warnings
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_pip.common.checks import build_with, check_int_arg, check_kwargs, check_layers
from sb3_pip.common.features import RBFFeaturesExtractor
from sb3_pip.common.planners import BasePlanner, Generators, PlanResult, get_planner_class
from sb3_pip.common.value_critic import ValueCritic, ValueCriticPolicy, make_value_critic
from sb3_pip.common.world_model import Imagination, WorldModel
from sb3_pip.common.world_model.policy_prior import unroll_actor

ENSEMBLE_AGGREGATIONS = ("mean", "min", "mean_std")


def check_policy_arguments(net_arch: Any, planner_kwargs: Any, planner_seed: Any) -> None:
    """The types and ranges of :class:`PIPPolicy`'s arguments, each with a ``ValueError`` naming it."""
    if net_arch is not None:
        check_layers(net_arch, "net_arch")
    check_kwargs(planner_kwargs, "planner_kwargs")
    check_int_arg(planner_seed, "planner_seed")


class PIPPolicy(ValueCriticPolicy):
    """
    Policy of PIP: a planner optimises action sequences through the world model
    (:class:`~sb3_pip.common.world_model.WorldModel`), scores them with the critic ``V(s)`` summed over the predicted
    states, and returns the first action of the best plan.

    Planning objective (:meth:`plan_values`, per-step values the planner sums with its ``discount``): by default the
    paper's ``v_n = V(s_{n+1})`` for the ``N`` predicted states. With a reward model in the world model it is TD-MPC's
    and LOOP's ``sum_{n<N} gamma^n r_hat(s_n, a_n, s_{n+1}) + gamma^N V(s_N)``, given to the planner as
    ``v_n = r_hat_n`` (``n < N - 1``), ``v_{N-1} = r_hat_{N-1} + gamma V(s_N)`` with the planner's ``discount`` set to
    ``gamma`` (the reward part's ``discount``). With an ensemble dynamics model (``dynamics_is_ensemble``) each member
    unrolls the plan on its own and the per-step values are aggregated over the members (``ensemble_aggregation``).
    With a policy prior in the world model, its plan (:meth:`prior_proposals`) is tried in every search.

    The world model is given at construction or, as :class:`~sb3_pip.PIP` does once SB3 has built the policy, by
    :meth:`set_world_model`; the planners are built with it.

    Two planner instances keep separate warm-start memories: ``planner`` for exploring (``deterministic=False``,
    training rollouts) and ``eval_planner`` for ``deterministic=True`` (evaluation), whose random numbers come from one
    generator per observation row seeded with ``planner_seed`` and that row (:meth:`row_generators`): each row's
    action is a function of that row, whatever the batch, and its warm-start memory is used only when
    :meth:`predict` is given ``episode_start``, as a recurrent state (see :meth:`predict`).

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param lr_schedule: critic learning-rate schedule
    :param net_arch: critic hidden layers (default 256-256; Table I: 1024-512-256 for the pendulum, 64-64-32 for the
        grid world)
    :param activation_fn: critic activation (relu in the paper)
    :param features_extractor_class: features of the critic (:class:`~sb3_pip.PIP` passes the environment's RBF grid or
        standardised observations; built alone, the RBF grid)
    :param features_extractor_kwargs: their keyword arguments (e.g. ``n_centers=(5, 5, 17)``)
    :param normalize_images: as in SB3
    :param optimizer_class: critic optimizer
    :param optimizer_kwargs: its keyword arguments
    :param planner_class: a :class:`~sb3_pip.common.planners.BasePlanner` subclass or its name (``"pso"``, ``"cem"``)
    :param planner_kwargs: keyword arguments of the planner (e.g. ``n_particles``, ``n_iterations``, ``plan_length``,
        ``c1``, ``c2``, ``w``, ``n_neighbors``, ``discount``, ``warm_start``)
    :param world_model: the world model the planner unrolls (``None``: given later by :meth:`set_world_model`, as
        :class:`~sb3_pip.PIP` does)
    :param planner_seed: seed of the per-row generators of ``deterministic=True`` planning (:meth:`row_generators`)
    :param ensemble_aggregation: how per-step values of an ensemble's members are combined: ``"mean"``, ``"min"``
        (pessimistic) or ``"mean_std"`` (mean minus ``disagreement_penalty`` times their standard deviation); ignored
        without an ensemble
    :param disagreement_penalty: weight of the members' standard deviation in ``"mean_std"``, >= 0
    :param exploration_bonus: weight ``beta >= 0`` of an optimism bonus for exploring (needs an ensemble model): while
        training (``deterministic=False``) each step's value gains ``beta`` times the members' disagreement on the
        predicted state (:meth:`step_disagreement`), so plans head where the model is unsure, which is where no data
        has been collected yet; evaluation (``deterministic=True``) plans without it. ``0``: off
    """

    space_reasons = ("PIP", "PIP plans continuous actions", " so the dynamics model and planner can handle it")

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        features_extractor_class: type[BaseFeaturesExtractor] = RBFFeaturesExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        planner_class: type[BasePlanner] | str = "pso",
        planner_kwargs: dict[str, Any] | None = None,
        world_model: WorldModel | None = None,
        planner_seed: int = 0,
        ensemble_aggregation: str = "mean",
        disagreement_penalty: float = 1.0,
        exploration_bonus: float = 0.0,
    ) -> None:
        self.check_spaces(observation_space, action_space)  # first: the other checks assume Box spaces
        if ensemble_aggregation not in ENSEMBLE_AGGREGATIONS:
            raise ValueError(
                f"ensemble_aggregation={ensemble_aggregation!r} is not one of {ENSEMBLE_AGGREGATIONS}: pass "
                "policy_kwargs=dict(ensemble_aggregation='mean' | 'min' | 'mean_std')."
            )
        if (
            not isinstance(disagreement_penalty, (int, float))
            or not math.isfinite(disagreement_penalty)
            or disagreement_penalty < 0
        ):
            raise ValueError(f"disagreement_penalty must be a finite number >= 0, got {disagreement_penalty!r}.")
        if (
            isinstance(exploration_bonus, bool)
            or not isinstance(exploration_bonus, (int, float))
            or not math.isfinite(exploration_bonus)
            or exploration_bonus < 0
        ):
            raise ValueError(
                f"exploration_bonus must be a finite number >= 0, got {exploration_bonus!r}: e.g. "
                "policy_kwargs=dict(exploration_bonus=1.0) with dynamics_model='ensemble'."
            )
        check_policy_arguments(net_arch, planner_kwargs, planner_seed)
        super().__init__(
            observation_space,
            action_space,
            [256, 256] if net_arch is None else list(net_arch),
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            squash_output=False,
        )
        self.planner_class = get_planner_class(planner_class)
        self.planner_kwargs = dict(planner_kwargs or {})
        self.planner_seed = planner_seed
        self.ensemble_aggregation = ensemble_aggregation
        self.disagreement_penalty = float(disagreement_penalty)
        self.exploration_bonus = float(exploration_bonus)
        self.world_model: WorldModel | None = None
        self.last_plan: PlanResult | None = None
        #: ``(B,)`` disagreement of the ensemble's members along the last best plans (``None`` without an ensemble)
        self.last_disagreement: th.Tensor | None = None
        #: whether :meth:`predict` has warned that it plans through a dynamics model not fitted yet (once per policy)
        self.warned_unfitted = False
        self._build(lr_schedule)
        if world_model is not None:
            self.set_world_model(world_model)

    def _build(self, lr_schedule: Schedule) -> None:
        self._build_critic()
        self.optimizer = self.optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self._build_planners(self.planner_kwargs)

    def _build_planners(self, planner_kwargs: dict[str, Any]) -> None:
        """The exploring planner and the evaluation planner, with fresh warm-start memories."""
        bounds = {"action_low": self.action_space.low, "action_high": self.action_space.high}
        self.planner = build_with(self.planner_class, "planner_kwargs", **bounds, **planner_kwargs)
        self.eval_planner = self.planner_class(**bounds, **copy.deepcopy(planner_kwargs))

    def set_world_model(self, world_model: WorldModel) -> None:
        """
        Plan through ``world_model`` (a submodule from now on: its weights travel in the state dict), and build the
        planners for it (with a reward model, their ``discount`` is the reward part's: they are built again).

        :raises ValueError: for an ``exploration_bonus`` without an ensemble dynamics model, or a planner ``discount``
            that is not the reward model's
        """
        if not isinstance(world_model, WorldModel):
            raise ValueError(f"world_model must be a sb3_pip.common.world_model.WorldModel, got {type(world_model).__name__}.")
        dynamics = world_model.dynamics
        if self.exploration_bonus > 0 and not dynamics.is_ensemble:
            raise ValueError(
                f"exploration_bonus={self.exploration_bonus} rewards the disagreement of an ensemble's members, and the "
                f"dynamics model ({type(dynamics.model).__name__}) is not an ensemble: use dynamics_model='ensemble' or "
                "set exploration_bonus=0."
            )
        reward = world_model.reward
        if reward is not None:
            discount = self.planner_kwargs.get("discount")
            if discount is not None and not math.isclose(discount, reward.discount):
                raise ValueError(
                    f"With reward_model=True plans score sum_n gamma^n r_hat_n + gamma^N V(s_N), so the planner's "
                    f"discount must be gamma={reward.discount}, got discount={discount}: drop `discount` from "
                    "planner_kwargs."
                )
            self._build_planners({"discount": reward.discount, **self.planner_kwargs})
        self.world_model = world_model

    def make_critic(self) -> ValueCritic:
        """A new state-value critic with its own features extractor."""
        return make_value_critic(self, self.net_arch, self.activation_fn)

    @property
    def planning_model(self) -> WorldModel:
        """The world model plans go through (a ``ValueError`` before :meth:`set_world_model`)."""
        if self.world_model is None:
            raise ValueError(
                "This PIPPolicy has no world model to plan through: build it through sb3_pip.PIP, or pass "
                "world_model= (or call set_world_model)."
            )
        return self.world_model

    @property
    def dynamics(self) -> nn.Module:
        """The dynamics model ``(obs, action) -> next_obs`` of the world model."""
        return self.planning_model.dynamics.model

    @property
    def dynamics_is_trainable(self) -> bool:
        """Whether the dynamics model is trained (it defines ``loss``: the contract of
        :mod:`sb3_pip.common.dynamics.base`)."""
        return self.planning_model.dynamics.is_trainable

    @property
    def dynamics_is_ensemble(self) -> bool:
        """Whether the dynamics model returns one prediction per member, ``(n_members, batch, obs_dim)``."""
        return self.planning_model.dynamics.is_ensemble

    # --- planning -------------------------------------------------------------------------------------------------

    def imagine(self, obs: th.Tensor, plans: th.Tensor) -> Imagination:
        """What the world model predicts along ``plans`` ``(B, P, N, A)`` from ``obs`` ``(B, obs_dim)``
        (:meth:`~sb3_pip.common.world_model.WorldModel.imagine`)."""
        return self.planning_model.imagine(obs, plans)

    def step_values(self, imagination: Imagination) -> th.Tensor:
        """Per-step values of plans given what the world model predicts along them: ``V(s_{n+1})`` (the paper's), or
        with a reward model ``r_hat(s_n, a_n, s_{n+1})`` plus ``gamma V(s_N)`` on the last step. Shape
        ``(*K, B, P, N)``.

        Where the world model predicts terminations (``p_n``: arriving in ``s_{n+1}`` ends the episode), nothing
        after a termination counts: each step is weighted by the probability that the episode is still running
        when it starts, ``prod_{k<n} (1 - p_k)``, and a step's value is ``(1 - p_n) V(s_{n+1}) + p_n r_end(s_{n+1})``
        (the predicted reward of a last step); with a reward model, ``gamma V(s_N)`` is weighted by the probability
        that the episode runs past the last step."""
        states, rewards, terminations, terminal_rewards = imagination
        last_value = None  # the bootstrap gamma V(s_N) of a reward model's score
        if rewards is None:
            values = self.critic.values(states)
            if terminations is not None:
                values = (1.0 - terminations) * values + terminations * terminal_rewards
        else:
            values = rewards
            last_value = self.planning_model.reward.discount * self.critic.values(states[..., -1, :])  # type: ignore[union-attr]
        if terminations is not None:
            running_after = th.cumprod(1.0 - terminations, dim=-1)
            values = th.cat((th.ones_like(running_after[..., :1]), running_after[..., :-1]), dim=-1) * values
            if last_value is not None:
                last_value = running_after[..., -1] * last_value
        if last_value is None:
            return values
        return th.cat((values[..., :-1], values[..., -1:] + last_value.unsqueeze(-1)), dim=-1)

    def model_step(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        """One step of the dynamics model, ``(M, obs_dim), (M, act_dim) -> (M, obs_dim)``; an ensemble's members
        averaged (the states a policy prior unrolls its actor through)."""
        next_obs = self.dynamics(obs, action)
        return next_obs.mean(dim=0) if self.dynamics_is_ensemble else next_obs

    def policy_scores(self, obs: th.Tensor, actor: nn.Module) -> th.Tensor:
        """The planner's score of the plan ``actor`` makes from each row of ``obs`` ``(B, obs_dim)``: the actor
        unrolled closed-loop through :meth:`model_step` for a plan's length, its per-step values
        (:meth:`step_values`) summed with the planner's discount, ``(B,)``. Differentiable (with a differentiable
        dynamics model): what a policy prior learns to maximise."""
        plans, states = unroll_actor(actor, self.model_step, obs, self.planner.plan_length)
        values = self.step_values(self.planning_model.imagination_of(obs, plans, states))[:, 0]  # (B, N)
        return self.planner.discounted_sum(values)

    def prior_proposals(
        self, obs: th.Tensor, planner: BasePlanner | None = None, generator: Generators = None
    ) -> th.Tensor | None:
        """The policy prior's plans from ``obs`` ``(B, obs_dim)``, which every search tries: ``(B, M, N, A)``, the
        prior's own plan first, then ``M - 1`` Gaussian draws around it (the prior's ``n_proposals`` and
        ``proposal_noise``), drawn by ``planner`` (default: the exploring one) from ``generator``; ``None`` without a
        prior, or before it has learned."""
        prior = self.planning_model.policy_prior
        if prior is None or not prior.is_active:
            return None
        planner = self.planner if planner is None else planner
        plans = prior.propose(obs, self.model_step, planner.plan_length)
        if prior.n_proposals == 1:
            return plans
        batch, (low, high) = obs.shape[0], planner.flat_bounds()
        std = (prior.proposal_noise * (high - low) / 2).expand(batch, planner.plan_dim)
        draws = planner.gaussian_plans(plans.reshape(batch, planner.plan_dim).to(std), std, prior.n_proposals, generator)
        return draws.reshape(batch, prior.n_proposals, planner.plan_length, planner.action_dim)

    def aggregate_members(self, values: th.Tensor) -> th.Tensor:
        """Combine per-step values of an ensemble's members ``(K, ...)`` into ``(...)`` (``ensemble_aggregation``)."""
        if self.ensemble_aggregation == "min":
            return values.amin(dim=0)
        mean = values.mean(dim=0)
        if self.ensemble_aggregation == "mean_std":
            return mean - self.disagreement_penalty * values.std(dim=0, correction=0)
        return mean

    def step_disagreement(self, states: th.Tensor) -> th.Tensor:
        """Disagreement of an ensemble's members on predicted ``states`` ``(K, B, P, N, obs_dim)``: their standard
        deviation per observation dimension, in units of the model's typical one-step change (its ``delta_std``
        normaliser, where it has one), averaged over the dimensions: ``(B, P, N)``."""
        spread = states.std(dim=0, correction=0)
        scale = getattr(self.dynamics, "delta_std", None)
        if isinstance(scale, th.Tensor):
            spread = spread / scale
        return spread.mean(dim=-1)

    def plan_values(self, obs: th.Tensor, plans: th.Tensor, explore: bool = False) -> th.Tensor:
        """Per-step values of ``plans`` ``(B, P, N, A)`` from ``obs``: ``(B, P, N)``, the planner's objective (see
        the class docstring); with ``explore`` and an ``exploration_bonus``, plus the bonus."""
        imagination = self.imagine(obs, plans)
        values = self.step_values(imagination)
        if not self.dynamics_is_ensemble:
            return values
        values = self.aggregate_members(values)
        if explore and self.exploration_bonus > 0:
            values = values + self.exploration_bonus * self.step_disagreement(imagination.states)
        return values

    def plan_disagreement(self, obs: th.Tensor, plans: th.Tensor) -> th.Tensor:
        """Disagreement of an ensemble's members on ``plans`` ``(B, P, N, A)``: the standard deviation over the
        members of the predicted states, averaged over steps and observation dimensions, ``(B, P)``."""
        if not self.dynamics_is_ensemble:
            raise ValueError(f"The dynamics model ({type(self.dynamics).__name__}) is not an ensemble: it cannot disagree.")
        return self.imagine(obs, plans).states.std(dim=0, correction=0).mean(dim=(-2, -1))

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        # SB3's path (forward): deterministic plans start from scratch, exploring ones keep their warm start
        return self.plan(observation, deterministic, memory=not deterministic)

    def row_generators(self, obs: th.Tensor) -> list[th.Generator]:
        """The random numbers of deterministic plans: one generator per row of ``obs`` ``(B, obs_dim)``, seeded from
        ``planner_seed`` and that row's float32 bytes only (BLAKE2b), so a row's plan does not depend on the other
        rows, and successive states get fresh swarms."""
        rows = obs.detach().to("cpu", th.float32).contiguous().numpy()
        generators = []
        for row in rows:
            digest = hashlib.blake2b(row.tobytes(), digest_size=8, person=b"sb3-pip-plan", salt=self._seed_salt).digest()
            generator = th.Generator(device=obs.device)
            generator.manual_seed(int.from_bytes(digest, "little") >> 1)
            generators.append(generator)
        return generators

    @property
    def _seed_salt(self) -> bytes:
        return hashlib.blake2b(str(self.planner_seed).encode(), digest_size=16).digest()

    def plan(self, observation: PyTorchObs, deterministic: bool = False, memory: bool = True) -> th.Tensor:
        """
        The first action of the best plan for each row of ``observation`` ``(B, obs_dim)``, in the action space's units.

        :param observation: the observations, a tensor on the policy's device
        :param deterministic: plan with the evaluation planner and per-row random numbers (:meth:`row_generators`)
        :param memory: use (and update) the planner's warm-start memory
        """
        assert isinstance(observation, th.Tensor)
        obs = observation.float()
        if obs.ndim != 2 or obs.shape[0] == 0:
            raise ValueError(
                f"PIP plans for a batch of observations of shape (n, obs_dim) with n >= 1, got shape {tuple(obs.shape)}: "
                "pass one observation of shape (obs_dim,) or a non-empty batch."
            )
        self.check_finite_observations(obs, "plans start from the observation")
        planner = self.eval_planner if deterministic else self.planner
        if planner.device != obs.device:
            planner.to(obs.device)
        # deterministic: per-row random numbers, and the warm-start memory only where predict() was given episode_start
        generator = self.row_generators(obs) if deterministic else None
        with th.no_grad():
            explore = not deterministic
            objective = lambda plans: self.plan_values(obs, plans, explore)  # noqa: E731
            proposals = self.prior_proposals(obs, planner, generator)
            result = planner.plan(objective, obs.shape[0], generator=generator, memory=memory, proposals=proposals)
            self._check_plans(obs, result)
            if self.dynamics_is_ensemble:
                self.last_disagreement = self.plan_disagreement(obs, result.best_plan.unsqueeze(1)).squeeze(1)
        self.last_plan = result
        return result.actions

    def _check_plans(self, obs: th.Tensor, result: PlanResult) -> None:
        """A ``ValueError`` for rows whose best plan the dynamics model unrolls into NaN or inf, or that have no plan of
        finite score, naming the model that gives the non-finite values (the best plans are unrolled once more: a
        small fraction of the search's cost)."""
        states = self.imagine(obs, result.best_plan.unsqueeze(1)).states  # (*K, B, 1, N, obs_dim)
        rows_first = states.movedim(-4, 0) if self.dynamics_is_ensemble else states
        bad_states = ~th.isfinite(rows_first).flatten(1).all(dim=1)
        bad_scores = ~(th.isfinite(result.best_value) & th.isfinite(result.best_plan).flatten(1).all(dim=1))
        if not bool((bad_states | bad_scores).any()):
            return
        dynamics = type(self.dynamics).__name__
        if bool(bad_states.any()):
            bad = bad_states
            cause = f"the dynamics model ({dynamics}) predicts NaN or inf states along its best plan"
        else:
            bad = bad_scores
            if not bool(th.isfinite(self.critic.values(states)).all()):
                cause = "no plan has a finite score: the critic V(s) returns NaN or inf for the predicted states"
            elif self.planning_model.reward is not None:
                cause = "no plan has a finite score: the reward model or the critic returns NaN or inf along the plans"
            else:
                cause = f"no plan has a finite score: the critic or the dynamics model ({dynamics}) returns NaN or inf"
        raise ValueError(
            f"PIP cannot plan for observation row(s) {bad.nonzero().flatten().tolist()[:8]}: "
            f"{cause}. Plans are scored through the dynamics model and the critic, so both must return finite values."
        )

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        The first action of the best plan for each observation (SB3's ``predict``).

        ``deterministic=True`` is a function of each observation row alone (and the model): its planner's random
        numbers come from a generator per row seeded with ``planner_seed`` and that row's bytes, so the same
        observation gives the same action however often and in whatever batch it comes. Without ``episode_start`` the
        plan starts from scratch (no warm start). With ``episode_start`` (SB3's ``evaluate_policy`` and rl-zoo's
        ``enjoy`` pass it) the warm-start memory of the evaluation planner is kept from call to call like a recurrent
        state, per row: the previous plan, shifted by one step, seeds the next search, and rows where
        ``episode_start`` is true start afresh. ``deterministic=False`` (training) always plans with the exploring
        planner's memory.

        A trainable dynamics model that has not been fitted yet (``learn()`` fits it once ``learning_starts`` random
        steps are collected, and plans only after that) is planned through as it is, with a ``UserWarning`` the first
        time (once per policy) that says so and how to fit it.
        """
        self._warn_if_unfitted()
        # A new episode makes the warm-start memory of that env meaningless: forget it.
        if episode_start is not None:
            planner = self.eval_planner if deterministic else self.planner
            planner.reset(np.asarray(episode_start, dtype=bool).reshape(-1))
        # SB3's BasePolicy.predict, with the memory decided here: its _predict cannot be told about episode_start
        self.set_training_mode(False)
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(
                "predict() got a tuple (obs, info), as a Gymnasium env's reset() returns: pass the observation alone."
            )
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        actions = self.plan(obs_tensor, deterministic, memory=episode_start is not None or not deterministic)
        actions_np = np.clip(
            actions.cpu().numpy().reshape((-1, *self.action_space.shape)), self.action_space.low, self.action_space.high
        )
        return (actions_np if vectorized_env else actions_np.squeeze(axis=0)), state

    def _warn_if_unfitted(self) -> None:
        """A ``UserWarning``, the first time only, where the plans go through a trainable dynamics model that has not
        been fitted yet: its predictions are those of its initial random weights."""
        if self.warned_unfitted or self.world_model is None or self.world_model.dynamics.is_fitted:
            return
        self.warned_unfitted = True
        warnings.warn(
            f"PIP plans through its dynamics model ({type(self.dynamics).__name__}), which has not been fitted yet: "
            "its predictions come from its initial random weights, so the plans follow no real dynamics. learn() fits "
            "it once learning_starts random steps are collected, and plans only after that. To plan through a "
            "fitted model, train past learning_starts (model.learn(total_timesteps) with total_timesteps > "
            "learning_starts), call model.pretrain_dynamics() once the replay buffer holds transitions, or load a "
            "fitted one (PIP.load of a trained model, or PIP(..., dynamics_model='path/to/dynamics.pt')).",
            UserWarning,
            stacklevel=3,
        )

    def record_planning(self, logger: Logger, elapsed: float, n_envs: int) -> None:
        """Record the last plans (``planner/best_value``, ``mean_value``, an ensemble's ``disagreement``) and their
        time, ``elapsed`` seconds for the ``n_envs`` decisions (``planner/time_per_step_ms``, ``decisions_per_s``)."""
        if self.last_plan is not None:
            logger.record_mean("planner/best_value", self.last_plan.best_value.mean().item())
            logger.record_mean("planner/mean_value", self.last_plan.mean_value.mean().item())
        if self.last_disagreement is not None:
            logger.record_mean("planner/disagreement", self.last_disagreement.mean().item())
        logger.record_mean("planner/time_per_step_ms", 1000.0 * elapsed)
        logger.record_mean("planner/decisions_per_s", n_envs / max(elapsed, 1e-9))

    def reset_planners(self) -> None:
        """Forget the warm-start memory of both planners."""
        self.planner.reset()
        self.eval_planner.reset()

    def update_progress(self, progress_remaining: float) -> None:
        """Evaluate the planners' exploration schedules at ``progress_remaining`` (1 at the start, 0 at the end)."""
        self.planner.update_progress(progress_remaining)
        self.eval_planner.update_progress(progress_remaining)

    # The planners' warm-start memories travel in the state dict, so save/load restores them.
    def get_extra_state(self) -> dict[str, Any]:
        return {
            name: {"warm_plan": planner.warm_plan, "warm_valid": planner.warm_valid}
            for name, planner in (("planner", self.planner), ("eval_planner", self.eval_planner))
        }

    def set_extra_state(self, state: dict[str, Any]) -> None:
        for name, planner in (("planner", self.planner), ("eval_planner", self.eval_planner)):
            memory = state.get(name, {})
            planner.warm_plan = memory.get("warm_plan")
            if memory.get("warm_valid") is not None:
                planner.warm_valid = memory["warm_valid"].to(planner.device)


MlpPolicy = PIPPolicy
