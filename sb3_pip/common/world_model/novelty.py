"""The world model's novelty part. Random network distillation (Burda et al., ICLR 2019): how unlike the data seen so
far an observation is, as an intrinsic reward that the critic learns, so that the value of unexplored states (and the
plans heading there) rises."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

from sb3_pip.common.checks import build_with, check_int_arg, check_layers, check_real
from sb3_pip.common.value_critic import optimizer_step
from sb3_pip.common.world_model.base import FitContext, WorldModelPart

__all__ = ["NoveltyPart", "RNDNovelty", "add_intrinsic_reward"]

#: standardised observations are clipped to this many standard deviations, as in the RND paper
OBS_CLIP = 5.0


class RNDNovelty(nn.Module):
    """
    Novelty of observations by random network distillation: a fixed, randomly initialised target network ``f`` and a
    predictor ``g`` trained to match it on the observations seen (:meth:`update`). The novelty of ``s`` is
    ``||g(s) - f(s)||^2`` divided by the running mean of that error over the training batches: about 1 on data
    like the data seen so far once the error has settled (below 1 while it still falls fast, as the mean lags), and
    larger on states the predictor has not been trained near, up to
    ``max_novelty`` (a state far from all data would otherwise score thousands, and its reward swamp the critic).

    The networks read observations standardised by running statistics of the training batches (clipped to
    ``[-5, 5]``), so it works on bounded and unbounded boxes alike. The statistics, the error scale and both networks
    are in the state dict; the predictor's optimizer is ``self.optimizer``.

    :param obs_dim: observation size (1-D)
    :param net_arch: hidden layer sizes of the target and the predictor
    :param embedding_dim: output size of both networks
    :param learning_rate: Adam learning rate of the predictor, > 0
    :param error_momentum: momentum of the running mean of the prediction error, in ``[0, 1)``
    :param max_novelty: the largest novelty, > 0
    """

    def __init__(
        self,
        obs_dim: int,
        net_arch: list[int] | tuple[int, ...] = (64, 64),
        embedding_dim: int = 16,
        learning_rate: float = 1e-3,
        error_momentum: float = 0.99,
        max_novelty: float = 5.0,
    ) -> None:
        super().__init__()
        check_int_arg(obs_dim, "obs_dim", 1)
        self.net_arch = check_layers(net_arch, "intrinsic_reward_kwargs net_arch")
        self.embedding_dim = check_int_arg(embedding_dim, "intrinsic_reward_kwargs embedding_dim", 1)
        self.learning_rate = check_real(learning_rate, "intrinsic_reward_kwargs learning_rate", 0.0, low_open=True)
        self.error_momentum = check_real(error_momentum, "intrinsic_reward_kwargs error_momentum", 0.0, 1.0, high_open=True)
        self.max_novelty = check_real(max_novelty, "intrinsic_reward_kwargs max_novelty", 0.0, low_open=True)
        self.target = nn.Sequential(*create_mlp(obs_dim, self.embedding_dim, self.net_arch, nn.ReLU))
        self.predictor = nn.Sequential(*create_mlp(obs_dim, self.embedding_dim, self.net_arch, nn.ReLU))
        self.target.requires_grad_(False)
        self.register_buffer("obs_count", th.zeros(()))
        self.register_buffer("obs_mean", th.zeros(obs_dim))
        self.register_buffer("obs_m2", th.zeros(obs_dim))  # sum of squared deviations (Chan et al.'s parallel Welford)
        self.register_buffer("error_scale", th.zeros(()))  # 0 until the first update
        self.optimizer = th.optim.Adam(self.predictor.parameters(), lr=self.learning_rate)

    def _standardize(self, obs: th.Tensor) -> th.Tensor:
        if self.obs_count < 2:
            return obs.clamp(-OBS_CLIP, OBS_CLIP)
        std = (self.obs_m2 / (self.obs_count - 1)).sqrt().clamp_min(1e-6)
        return ((obs - self.obs_mean) / std).clamp(-OBS_CLIP, OBS_CLIP)

    def errors(self, obs: th.Tensor) -> th.Tensor:
        """The predictor's squared error per observation, ``(*batch,)``, with gradients for the predictor."""
        x = self._standardize(obs.float())
        return (self.predictor(x) - self.target(x)).pow(2).mean(dim=-1)

    @th.no_grad()
    def _novelty(self, errors: th.Tensor) -> th.Tensor:
        """Errors divided by the running error scale, capped at ``max_novelty`` (0 before any :meth:`update`)."""
        if self.error_scale <= 0:
            return th.zeros_like(errors)
        return (errors / self.error_scale).clamp_max(self.max_novelty)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """Novelty of each observation ``(*batch, obs_dim)``: ``(*batch,)`` (0 before any :meth:`update`)."""
        with th.no_grad():
            return self._novelty(self.errors(obs))

    @th.no_grad()
    def _update_statistics(self, obs: th.Tensor, batch_error: float) -> None:
        n, mean = float(obs.shape[0]), obs.mean(dim=0)
        delta, total = mean - self.obs_mean, self.obs_count + n
        self.obs_m2 += ((obs - mean) ** 2).sum(dim=0) + delta**2 * self.obs_count * n / total
        self.obs_mean += delta * n / total
        self.obs_count.fill_(total)
        if self.error_scale <= 0:
            self.error_scale.fill_(max(batch_error, 1e-12))
        else:
            self.error_scale.mul_(self.error_momentum).add_((1.0 - self.error_momentum) * batch_error)

    def update(self, obs: th.Tensor) -> th.Tensor:
        """
        One predictor step on a batch of observations ``(batch, obs_dim)``, after the running statistics took it in.

        :return: the batch's novelty before this batch was taken in (as :meth:`forward` gave it), ``(batch,)``
        """
        obs = obs.float().reshape(-1, obs.shape[-1])
        errors = self.errors(obs)
        novelty = self._novelty(errors)  # what forward() gives before this batch
        self._update_statistics(obs, float(errors.detach().mean()))
        optimizer_step(self.optimizer, errors.mean(), "RND predictor's loss")
        return novelty

    def constructor_kwargs(self) -> dict[str, Any]:
        return {
            "obs_dim": int(self.obs_mean.shape[0]),
            "net_arch": self.net_arch,
            "embedding_dim": self.embedding_dim,
            "learning_rate": self.learning_rate,
            "error_momentum": self.error_momentum,
            "max_novelty": self.max_novelty,
        }


def add_intrinsic_reward(
    replay_data: ReplayBufferSamples, novelty: RNDNovelty, weight: float | th.Tensor
) -> ReplayBufferSamples:
    """
    The minibatch with ``weight`` times the novelty of each next observation added to its reward (the novelty of the
    predictor before this batch trains it, :meth:`RNDNovelty.update`). For n-step samples
    (:class:`~sb3_pip.common.n_step_buffer.StepwiseNStepSamples`) the novelty after each of the n steps is added
    with that step's discount, as the environment's rewards are summed, and the predictor trains on the observations
    after the first step.

    :raises ValueError: for n-step samples without each step's next observation (SB3's own ``NStepReplayBuffer``)
    """
    step_observations = getattr(replay_data, "step_next_observations", None)
    if step_observations is None:
        if getattr(replay_data, "discounts", None) is not None:
            raise ValueError(
                "intrinsic_reward with n_steps > 1 needs n-step samples that hold each step's next observation: leave "
                "replay_buffer_class unset (PIP then uses sb3_pip.common.n_step_buffer.StepwiseNStepReplayBuffer), "
                "or set n_steps=1."
            )
        bonus = novelty.update(replay_data.next_observations)
    else:
        later = novelty(step_observations[:, 1:])  # before the predictor's step on the first ones
        per_step = th.cat([novelty.update(step_observations[:, 0]).unsqueeze(1), later], dim=1)
        bonus = (per_step * replay_data.step_discounts).sum(dim=1)  # type: ignore[attr-defined]
    return replay_data._replace(rewards=replay_data.rewards + weight * bonus.reshape(replay_data.rewards.shape))


class NoveltyPart(WorldModelPart):
    """
    The novelty estimate as a part of the world model: :meth:`shape_batch` adds ``weight`` times the novelty of each
    next observation to the critic's rewards, and the predictor takes its step on that same minibatch (the novelty of
    a batch is the predictor's before it learns from the batch, as in random network distillation).

    With ``fade_half_life`` the intrinsic reward is for finding the task's reward: it keeps its full weight until
    the critic first learns from a transition whose reward is positive, and from then on its weight halves every
    ``fade_half_life`` critic minibatches, so exploring gives way to the reward it found. The count of minibatches
    since that first reward is in the state dict (:attr:`current_weight` goes on after a load).

    :param observation_space: the observation space the policy sees
    :param action_space: the action space
    :param weight: the intrinsic reward's weight, > 0 (PIP's ``intrinsic_reward``)
    :param fade_half_life: critic minibatches over which the weight halves once a positive reward was learned
        from, >= 1; ``None``: the weight never fades
    :param rnd_kwargs: keyword arguments of :class:`RNDNovelty` (PIP's ``intrinsic_reward_kwargs``)
    """

    name = "novelty"

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        weight: float = 1.0,
        fade_half_life: int | None = None,
        **rnd_kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space)
        obs_dim = int(np.prod(observation_space.shape))  # type: ignore[arg-type]
        self.rnd = build_with(RNDNovelty, "intrinsic_reward_kwargs", obs_dim, **rnd_kwargs)
        self.weight = float(weight)
        self.fade_half_life = None
        if fade_half_life is not None:
            self.fade_half_life = check_int_arg(fade_half_life, "intrinsic_reward_kwargs fade_half_life", 1)
            # minibatches since the first one with a positive reward; -1: none yet
            self.register_buffer("batches_since_reward", th.tensor(-1, dtype=th.long))

    @property
    def current_weight(self) -> float:
        """The intrinsic reward's weight now: ``weight``, halved every ``fade_half_life`` minibatches once a positive
        reward was learned from."""
        return float(self._weight())

    def _weight(self) -> th.Tensor | float:
        """:attr:`current_weight`, as a tensor on the part's device when it fades (read without a host sync)."""
        if self.fade_half_life is None:
            return self.weight
        batches = self.batches_since_reward
        faded = th.exp2(-batches.clamp_min(0).double() / self.fade_half_life)
        return self.weight * th.where(batches < 0, th.ones_like(faded), faded)  # float64, as the weight it replaced

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """The novelty of each observation (:meth:`RNDNovelty.forward`)."""
        return self.rnd(obs)

    def shape_batch(self, replay_data: ReplayBufferSamples) -> ReplayBufferSamples:
        if self.fade_half_life is not None:
            # counting on once it started; 0 at the first minibatch with a positive reward; on the device, no host sync
            batches = self.batches_since_reward
            started = (replay_data.rewards > 0).any().to(batches.device)
            self.batches_since_reward.copy_(th.where(batches >= 0, batches + 1, th.where(started, 0, -1)))
        return add_intrinsic_reward(replay_data, self.rnd, self._weight())

    def fit_batches(self, batches: list[ReplayBufferSamples], context: FitContext) -> None:
        if self.fade_half_life is not None:
            context.record("train/intrinsic_weight", self.current_weight)

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        return {"optimizer": self.rnd.optimizer}
