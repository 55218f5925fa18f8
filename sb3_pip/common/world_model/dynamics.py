"""The world model's dynamics part: the model ``M(s, a) -> s'`` the planner unrolls, its optimizer and its fits."""

from __future__ import annotations

import dataclasses
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from torch import nn

from sb3_pip.common.checks import check_kwargs, check_real
from sb3_pip.common.dynamics import DynamicsTrainer, FitSchedule, is_ensemble, is_trainable, unroll
from sb3_pip.common.world_model.base import FitContext, WorldModelPart

__all__ = [
    "DEFAULT_FIT",
    "DEFAULT_LEARNING_RATE",
    "FIT_SETTINGS",
    "RENAMED_ARGUMENTS",
    "DynamicsPart",
    "reject_renamed_arguments",
    "split_dynamics_kwargs",
]

#: PIP's fit of a learned model: 50 epochs on the random-exploration data, then up to 100 gradient steps every 100
#: environment steps, with early stopping on a held-out tenth
DEFAULT_FIT = FitSchedule(train_freq=100, gradient_steps=100)
#: the learning rate of a learned model's Adam optimizer
DEFAULT_LEARNING_RATE = 1e-3
#: the keys of ``dynamics_kwargs`` that set the fit, not the model
FIT_SETTINGS = ("learning_rate", *FitSchedule.names())
#: PIP's model-fit arguments of earlier versions and their key in ``dynamics_kwargs`` now
RENAMED_ARGUMENTS = {f"dynamics_{name}": name for name in FIT_SETTINGS}


def reject_renamed_arguments(algorithm: str, arguments: dict[str, Any]) -> None:
    """A ``TypeError`` for an argument of earlier versions (naming its new spelling) or an unknown one (as Python's)."""
    for name, value in arguments.items():
        if name in RENAMED_ARGUMENTS:
            raise TypeError(
                f"{algorithm}() takes the dynamics model's fit settings in one argument now: write "
                f"dynamics_kwargs=dict({RENAMED_ARGUMENTS[name]}={value!r}) instead of {name}={value!r}."
            )
        raise TypeError(f"{algorithm}.__init__() got an unexpected keyword argument {name!r}")


def split_dynamics_kwargs(dynamics_kwargs: Any) -> tuple[float, FitSchedule, dict[str, Any]]:
    """
    PIP's ``dynamics_kwargs``, checked once: the fit settings (``learning_rate`` and the fields of
    :class:`~sb3_pip.common.dynamics.FitSchedule`, PIP's defaults for those not given) and the model's own keyword
    arguments (the rest, e.g. ``net_arch``, ``n_members``, ``angle_pairs``).

    :return: ``(learning_rate, schedule, model_kwargs)``
    :raises ValueError: for a setting out of its range, naming it as ``dynamics_kwargs <name>``
    """
    kwargs = check_kwargs(dynamics_kwargs, "dynamics_kwargs")
    fit = {name: kwargs[name] for name in FIT_SETTINGS if name in kwargs}
    learning_rate = fit.pop("learning_rate", DEFAULT_LEARNING_RATE)
    check_real(learning_rate, "dynamics_kwargs learning_rate", 0.0, low_open=True, hint=": e.g. 1e-3")
    schedule = FitSchedule.checked(prefix="dynamics_kwargs ", **{**dataclasses.asdict(DEFAULT_FIT), **fit})
    return float(learning_rate), schedule, {name: value for name, value in kwargs.items() if name not in FIT_SETTINGS}


class DynamicsPart(WorldModelPart):
    """
    The dynamics model as a part of the world model. A trainable model (one that defines ``loss``: the contract of
    :mod:`sb3_pip.common.dynamics.base`) gets an Adam optimizer and a :class:`~sb3_pip.common.dynamics.DynamicsTrainer`:
    :meth:`pretrain` is its first fit, :meth:`fit_replay` its online updates on the schedule's ``train_freq``. A model
    that is not trainable (the perfect model, a user's function) is only unrolled.

    :param observation_space: the observation space the policy sees
    :param action_space: the action space
    :param model: the module ``(obs, action) -> next_obs``
    :param learning_rate: learning rate of the optimizer of a trainable model
    :param schedule: how a trainable model is fitted
    """

    name = "dynamics"

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        model: nn.Module,
        learning_rate: float = DEFAULT_LEARNING_RATE,
        schedule: FitSchedule = DEFAULT_FIT,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.model = model
        self.optimizer: th.optim.Optimizer | None = None
        self.trainer: DynamicsTrainer | None = None
        if self.is_trainable:
            self.optimizer = th.optim.Adam(model.parameters(), lr=learning_rate)
            self.trainer = DynamicsTrainer(model, self.optimizer, action_space, schedule=schedule)

    @property
    def is_trainable(self) -> bool:
        """Whether the model is fitted (it defines ``loss``)."""
        return is_trainable(self.model)

    @property
    def learns(self) -> bool:
        return self.is_trainable

    @property
    def is_ensemble(self) -> bool:
        """Whether the model returns one prediction per member, ``(n_members, batch, obs_dim)``."""
        return is_ensemble(self.model)

    @property
    def is_fitted(self) -> bool:
        """Whether the model can be planned through: fitted once (a trainable model), or given (any other)."""
        return not self.is_trainable or bool(self.model.fitted)

    def imagine(self, obs: th.Tensor, plans: th.Tensor) -> th.Tensor:
        """Unroll ``plans`` ``(B, P, N, A)`` from ``obs`` ``(B, obs_dim)``: the predicted states ``(B, P, N, obs_dim)``,
        with an ensemble one unroll per member, ``(K, B, P, N, obs_dim)``."""
        batch, n_particles, plan_length, _ = plans.shape
        state = obs.unsqueeze(1).expand(batch, n_particles, obs.shape[-1]).reshape(batch * n_particles, -1)
        actions = plans.reshape(batch * n_particles, plan_length, -1)
        states = unroll(self.model, state, actions)  # (*K, B * P, N, obs_dim)
        lead = states.shape[:-3]  # () or (K,)
        return states.reshape(*lead, batch, n_particles, plan_length, -1)

    def pretrain(self, replay_buffer: ReplayBuffer, context: FitContext) -> dict[str, float]:
        """The first fit of a trainable model, on everything in the replay buffer (the random-exploration data)."""
        if self.trainer is None:
            raise ValueError(f"The dynamics model ({type(self.model).__name__}) has nothing to fit.")
        return self.trainer.pretrain(replay_buffer, context.num_timesteps, context.seed, context.logger, context.verbose)

    def fit_replay(self, replay_buffer: ReplayBuffer, context: FitContext) -> None:
        """An online update of a fitted model when one is due (every ``train_freq`` environment steps)."""
        if self.trainer is not None:
            self.trainer.train_online(replay_buffer, context.num_timesteps, context.logger)

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        return {} if self.optimizer is None else {"optimizer": self.optimizer}

    # The schedule's counter (environment steps at the last fit) travels in the state dict.
    def get_extra_state(self) -> dict[str, Any]:
        return {"last_update": 0 if self.trainer is None else self.trainer.last_update}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        if self.trainer is not None:
            self.trainer.last_update = int(state.get("last_update", 0))
