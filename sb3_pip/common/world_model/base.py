"""The interface of a world-model part: what :class:`~sb3_pip.common.world_model.WorldModel` asks of each piece."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

__all__ = ["FitContext", "WorldModelPart"]


class FitContext:
    """
    What a part's fit may need to know of the run, passed by the algorithm to
    :meth:`~sb3_pip.common.world_model.WorldModel.update`.

    :param num_timesteps: environment steps so far
    :param logger: the algorithm's logger (``train/...`` records)
    :param seed: the run's seed (``None``: none)
    :param verbose: 0 none, 1 info
    :param policy_scores: the planner's score of the plan an actor makes, differentiable:
        ``policy_scores(obs (B, obs_dim), actor) -> (B,)``, the actor unrolled closed-loop through the dynamics model
        for a plan's length and scored as the planner scores plans (a policy prior learns to maximise it); ``None``
        where the algorithm has none
    """

    def __init__(
        self,
        num_timesteps: int,
        logger: Logger | None = None,
        seed: int | None = None,
        verbose: int = 0,
        policy_scores: Callable[[th.Tensor, nn.Module], th.Tensor] | None = None,
    ) -> None:
        self.num_timesteps = num_timesteps
        self.logger = logger
        self.seed = seed
        self.verbose = verbose
        self.policy_scores = policy_scores

    def record(self, key: str, value: Any) -> None:
        """Record ``value`` under ``key`` when there is a logger."""
        if self.logger is not None:
            self.logger.record(key, value)


class WorldModelPart(nn.Module):
    """
    One learned (or given) piece of the world model: the dynamics model, a reward model, a novelty estimate, a
    policy prior, and whatever comes next (a latent encoder, an ensemble value). A part is an ``nn.Module``, so its
    weights and buffers travel in the policy's state dict; its optimizers are listed by :meth:`optimizers`, so the
    algorithm saves them with the model.

    A new part is one file with a subclass and one line in :data:`~sb3_pip.common.world_model.registry.PARTS`.
    Every hook has a default that does nothing, so a part overrides only what it takes part in:

    * :meth:`shape_batch`: change a critic minibatch before the critic learns from it (an intrinsic reward);
    * :meth:`fit_batches`: learn from the critic's minibatches of an update, after the critic did (a reward model);
    * :meth:`fit_replay`: learn from the whole replay buffer on the part's own schedule (the dynamics model);
    * :meth:`optimizers`: its optimizers by name, and :attr:`follows_learning_rate`: whether they follow the critic's
      learning-rate schedule.

    :param observation_space: the observation space the policy sees
    :param action_space: the action space
    """

    #: the part's name, the key of the world model and of the registry
    name: ClassVar[str] = ""
    #: whether the optimizers follow the algorithm's learning-rate schedule (SB3's ``_update_learning_rate``)
    follows_learning_rate: ClassVar[bool] = False

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box) -> None:
        super().__init__()
        self.observation_space = observation_space
        self.action_space = action_space

    @property
    def learns(self) -> bool:
        """Whether the part is fitted at all (default ``True``; the perfect dynamics model is not)."""
        return True

    def shape_batch(self, replay_data: ReplayBufferSamples) -> ReplayBufferSamples:
        """The minibatch the critic learns from (default: ``replay_data`` as it is)."""
        return replay_data

    def fit_batches(self, batches: list[ReplayBufferSamples], context: FitContext) -> None:
        """Learn from the minibatches the critic learned from in this update (default: nothing)."""

    def fit_replay(self, replay_buffer: ReplayBuffer, context: FitContext) -> None:
        """Learn from the replay buffer, when the part's schedule says so (default: nothing)."""

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        """The part's optimizers by name (default: none)."""
        return {}
