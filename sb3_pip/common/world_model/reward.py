"""The world model's reward part: a learned reward model ``r_hat(s, a, s')`` for planning objectives that add predicted
rewards (TD-MPC, LOOP), fitted on the critic's minibatches."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn
from torch.nn import functional as F

from sb3_pip.common.box_scaling import box_scaling
from sb3_pip.common.checks import build_with
from sb3_pip.common.dynamics.base import BoxModule
from sb3_pip.common.dynamics.trainer import unscale_actions
from sb3_pip.common.value_critic import optimizer_step
from sb3_pip.common.world_model.base import FitContext, WorldModelPart

__all__ = ["RewardModel", "RewardPart"]


class RewardModel(BoxModule):
    """
    An MLP ``r_hat(s, a, s')`` predicting the reward of a transition, on inputs scaled to ``[-1, 1]`` by the bounds of
    the observation and action boxes (a fixed map: nothing to fit or save besides the weights). Trained by mean squared
    error on replay-buffer transitions (:meth:`loss`).

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space (actions in the environment's units)
    :param net_arch: hidden layer sizes
    :param activation_fn: activation of the hidden layers
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        net_arch: list[int] | tuple[int, ...] = (256, 256),
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.set_hidden_layers(net_arch, activation_fn, "reward_model_kwargs")
        for name, space in (("obs", observation_space), ("act", action_space)):
            center, half = box_scaling(space)
            # rebuilt from the spaces, so not part of the state dict
            self.register_buffer(f"{name}_center", center, persistent=False)
            self.register_buffer(f"{name}_half", half, persistent=False)
        self.net = self.make_mlp(2 * self.obs_dim + self.act_dim, 1)

    def forward(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        """Predicted rewards for inputs of any common leading shape ``(*batch, dim)``: ``(*batch,)``."""
        lead = th.broadcast_shapes(obs.shape[:-1], action.shape[:-1], next_obs.shape[:-1])
        parts = [
            ((obs - self.obs_center) / self.obs_half).expand(*lead, obs.shape[-1]),
            ((action - self.act_center) / self.act_half).expand(*lead, action.shape[-1]),
            ((next_obs - self.obs_center) / self.obs_half).expand(*lead, next_obs.shape[-1]),
        ]
        return self.net(th.cat(parts, dim=-1)).squeeze(-1)

    def loss(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor, reward: th.Tensor) -> th.Tensor:
        """Mean squared error against the observed rewards (``reward`` of shape ``(batch,)`` or ``(batch, 1)``)."""
        return F.mse_loss(self(obs, action, next_obs), reward.reshape(-1))

    def fit_step(self, optimizer: th.optim.Optimizer, replay_data: ReplayBufferSamples) -> float:
        """One regression step on a replay minibatch (whose actions are scaled to ``[-1, 1]`` as SB3 stores them:
        they go back to the environment's units first); the loss before the step."""
        actions = unscale_actions(replay_data.actions, self.action_space)
        loss = self.loss(replay_data.observations, actions, replay_data.next_observations, replay_data.rewards)
        return optimizer_step(optimizer, loss, "reward model's loss")

    def constructor_kwargs(self) -> dict[str, Any]:
        return {**super().constructor_kwargs(), "net_arch": self.net_arch, "activation_fn": self.activation_fn}


class RewardPart(WorldModelPart):
    """
    The reward model as a part of the world model: :meth:`fit_batches` takes one regression step per critic minibatch
    (``train/reward_loss``), with an optimizer of the critic's class that follows the critic's learning-rate schedule.

    :param observation_space: the observation space the policy sees
    :param action_space: the action space
    :param discount: the discount of the imagined rewards in a plan's score (PIP's ``gamma``), in ``(0, 1]``
    :param optimizer_class: the optimizer's class (the critic's)
    :param learning_rate: its initial learning rate (the critic's)
    :param optimizer_kwargs: its keyword arguments (the critic's)
    :param model_kwargs: keyword arguments of :class:`RewardModel` (PIP's ``reward_model_kwargs``)
    """

    name = "reward_model"
    follows_learning_rate = True

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        discount: float = 0.95,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        learning_rate: float = 1e-3,
        optimizer_kwargs: dict[str, Any] | None = None,
        **model_kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.discount = float(discount)
        self.model = build_with(RewardModel, "reward_model_kwargs", observation_space, action_space, **model_kwargs)
        self.optimizer = optimizer_class(self.model.parameters(), lr=learning_rate, **(optimizer_kwargs or {}))

    def forward(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        """Predicted rewards (:meth:`RewardModel.forward`)."""
        return self.model(obs, action, next_obs)

    def fit_batches(self, batches: list[ReplayBufferSamples], context: FitContext) -> None:
        if batches:
            losses = [self.model.fit_step(self.optimizer, replay_data) for replay_data in batches]
            context.record("train/reward_loss", float(np.mean(losses)))

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        return {"optimizer": self.optimizer}
