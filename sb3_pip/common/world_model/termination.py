"""The world model's termination part: which states end an episode (a pole that fell, a goal reached), and the reward
of the step that ends it, learned from the terminations in the replay buffer, so that plans are scored as if nothing
follows a state that ends the episode. Until the first termination is seen it does nothing."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn
from torch.nn import functional as F

from sb3_pip.common.box_scaling import box_scaling
from sb3_pip.common.checks import check_layers, check_real
from sb3_pip.common.value_critic import optimizer_step
from sb3_pip.common.world_model.base import FitContext, WorldModelPart

__all__ = ["TerminationModel", "TerminationPart"]


class TerminationModel(nn.Module):
    """
    An MLP on an observation ``s'`` (scaled to ``[-1, 1]`` by the bounds of the observation box, where it has bounds)
    with two outputs: the logit of the probability that a transition arriving in ``s'`` ends the episode
    (``terminated``, not a time limit), and the reward of such a transition.

    :param observation_space: 1-D ``Box`` observation space
    :param net_arch: hidden layer sizes
    """

    def __init__(self, observation_space: spaces.Box, net_arch: list[int] | tuple[int, ...] = (64, 64)) -> None:
        super().__init__()
        self.net_arch = check_layers(net_arch, "termination_model_kwargs net_arch")
        center, half = box_scaling(observation_space)
        self.register_buffer("obs_center", center, persistent=False)  # rebuilt from the space, so not saved
        self.register_buffer("obs_half", half, persistent=False)
        obs_dim = int(np.prod(observation_space.shape))  # type: ignore[arg-type]
        self.net = nn.Sequential(*create_mlp(obs_dim, 2, self.net_arch, nn.ReLU))

    def forward(self, next_obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The termination logits and terminal rewards of observations ``(*batch, obs_dim)``: two ``(*batch,)``."""
        out = self.net((next_obs.float() - self.obs_center) / self.obs_half)
        return out[..., 0], out[..., 1]

    def loss(self, next_obs: th.Tensor, terminated: th.Tensor, rewards: th.Tensor) -> th.Tensor:
        """Binary cross-entropy of the terminations, plus the squared error of the predicted reward on the
        transitions that terminated (none: that term is 0)."""
        logits, predicted = self(next_obs)
        terminated, rewards = terminated.reshape(-1).float(), rewards.reshape(-1).float()
        loss = F.binary_cross_entropy_with_logits(logits, terminated)
        n_terminal = terminated.sum()
        if n_terminal > 0:
            loss = loss + (terminated * (predicted - rewards).pow(2)).sum() / n_terminal
        return loss


class TerminationPart(WorldModelPart):
    """
    The termination model as a part of the world model. :meth:`fit_batches` takes one step per critic minibatch
    (``train/termination_loss``) once the replay buffer has held a transition that ended its episode
    (``terminated``; SB3's buffers keep time limits apart), and from then on :meth:`forward` predicts, for the states
    of imagined plans, the probability that arriving there ends the episode and the reward of that last step.

    Until then it is inactive: it predicts nothing, learns nothing and has no optimizer to save, and its networks
    were drawn without moving torch's global random stream. So on a task whose episodes never end early (DeepMind
    Control, a time limit only) a run is the run without this part, number for number.

    :param observation_space: the observation space the policy sees
    :param action_space: the action space
    :param learning_rate: Adam learning rate, > 0
    :param net_arch: hidden layer sizes of :class:`TerminationModel`
    """

    name = "termination"

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        learning_rate: float = 1e-3,
        net_arch: list[int] | tuple[int, ...] = (64, 64),
    ) -> None:
        super().__init__(observation_space, action_space)
        self.learning_rate = check_real(learning_rate, "termination_model_kwargs learning_rate", 0.0, low_open=True)
        with th.random.fork_rng(devices=[]):  # drawn from the global stream, which is then as it was
            self.model = TerminationModel(observation_space, net_arch)
        self.register_buffer("terminations_seen", th.zeros(()))
        self.optimizer = th.optim.Adam(self.model.parameters(), lr=self.learning_rate)

    @property
    def is_active(self) -> bool:
        """Whether a termination has been seen (before, the part predicts and learns nothing)."""
        return bool(self.terminations_seen > 0)

    def forward(self, next_obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """The probability that arriving in each observation ends the episode, and the reward of that step:
        two ``(*batch,)``."""
        logits, rewards = self.model(next_obs)
        return th.sigmoid(logits), rewards

    def fit_batches(self, batches: list[ReplayBufferSamples], context: FitContext) -> None:
        new = sum(float(replay_data.dones.sum()) for replay_data in batches)
        self.terminations_seen += new
        if not self.is_active or not batches:
            return
        losses = [
            optimizer_step(
                self.optimizer,
                self.model.loss(replay_data.next_observations, replay_data.dones, replay_data.rewards),
                "termination model's loss",
            )
            for replay_data in batches
        ]
        context.record("train/termination_loss", float(np.mean(losses)))

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        return {"optimizer": self.optimizer} if self.is_active else {}

    def _load_from_state_dict(self, state_dict: Any, prefix: str, *args: Any) -> None:
        # a policy saved before this part existed has none of its entries: it stays as built, inactive (its own
        # entries go in, so that its submodules, loaded after it from the same dict, find theirs)
        if not any(key.startswith(prefix) for key in state_dict):
            self.terminations_seen.zero_()
            state_dict.update(self.state_dict(prefix=prefix))
        super()._load_from_state_dict(state_dict, prefix, *args)
