""":class:`WorldModel`: the parts of the world model behind one interface (imagine, update, save)."""

from __future__ import annotations

from contextlib import nullcontext
from typing import Any, NamedTuple

import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

from sb3_pip.common.timing import PhaseClock
from sb3_pip.common.world_model.base import FitContext, WorldModelPart
from sb3_pip.common.world_model.dynamics import DynamicsPart
from sb3_pip.common.world_model.novelty import NoveltyPart
from sb3_pip.common.world_model.policy_prior import PolicyPriorPart
from sb3_pip.common.world_model.registry import get_part_class
from sb3_pip.common.world_model.reward import RewardPart
from sb3_pip.common.world_model.termination import TerminationPart

__all__ = ["Imagination", "OptimizerGroup", "WorldModel"]


class Imagination(NamedTuple):
    """What the world model predicts along plans ``(B, P, N, A)`` from observations ``(B, obs_dim)``."""

    #: the predicted states ``s_1 .. s_N``, ``(B, P, N, obs_dim)``; an ensemble's members ``(K, B, P, N, obs_dim)``
    states: th.Tensor
    #: the predicted rewards ``r_hat(s_n, a_n, s_{n+1})``, ``(*K, B, P, N)``, or ``None`` without a reward model
    rewards: th.Tensor | None
    #: the probability that arriving in ``s_{n+1}`` ends the episode, ``(*K, B, P, N)``, or ``None`` without an
    #: active termination part
    terminations: th.Tensor | None = None
    #: the reward of a step that ends the episode in ``s_{n+1}``, ``(*K, B, P, N)`` (``None`` as ``terminations``)
    terminal_rewards: th.Tensor | None = None


class OptimizerGroup:
    """
    The optimizers of every part as one object with ``state_dict`` / ``load_state_dict``, so that an algorithm saves
    and loads them as one entry of SB3's ``_get_torch_save_params``.

    :param world_model: the world model whose parts' optimizers it groups
    """

    def __init__(self, world_model: WorldModel) -> None:
        self.world_model = world_model

    def state_dict(self) -> dict[str, Any]:
        return {name: optimizer.state_dict() for name, optimizer in self.world_model.optimizers().items()}

    def load_state_dict(self, state_dict: dict[str, Any], strict: bool = True) -> None:
        optimizers = self.world_model.optimizers()
        if strict and set(state_dict) != set(optimizers):
            raise ValueError(
                f"The saved world-model optimizers ({', '.join(sorted(state_dict)) or 'none'}) are not this model's "
                f"({', '.join(sorted(optimizers)) or 'none'}): load the file with the settings it was saved with."
            )
        for name, state in state_dict.items():
            if name in optimizers:
                optimizers[name].load_state_dict(state)


class WorldModel(nn.Module):
    """
    Every model of the environment PIP plans with: a :class:`~sb3_pip.common.world_model.DynamicsPart` and any other
    parts (:data:`~sb3_pip.common.world_model.registry.PARTS`), each a :class:`WorldModelPart`.

    * :meth:`imagine`: the states (and, with a reward model, rewards) predicted along plans, which the policy's
      planning objective scores with the critic;
    * :meth:`shape_batch`: a critic minibatch as the parts shape it (an intrinsic reward), inside the critic's loop;
    * :meth:`update`: every fit of an algorithm's update, once, after the critic's steps: each part learns from the
      critic's minibatches (:meth:`WorldModelPart.fit_batches`), then from the replay buffer on its own schedule
      (:meth:`WorldModelPart.fit_replay`);
    * :meth:`pretrain`: the dynamics model's first fit;
    * :attr:`optimizer_group`: every part's optimizer, saved and loaded as one piece (the weights travel in the
      policy's state dict, of which the world model is a submodule).

    :param dynamics: the dynamics part
    :param parts: the other parts, at most one of each name
    """

    def __init__(self, dynamics: DynamicsPart, parts: list[WorldModelPart] | tuple[WorldModelPart, ...] = ()) -> None:
        super().__init__()
        names = [part.name for part in (dynamics, *parts)]
        if len(set(names)) != len(names):
            raise ValueError(f"A world model holds one part of each name, got {names}.")
        self.parts = nn.ModuleDict({part.name: part for part in (dynamics, *parts)})
        self.optimizer_group = OptimizerGroup(self)

    @classmethod
    def build(cls, observation_space: spaces.Box, action_space: spaces.Box, parts: dict[str, dict[str, Any]]) -> WorldModel:
        """
        A world model from its parts by name (:data:`~sb3_pip.common.world_model.registry.PARTS`), each built with
        the spaces and its keyword arguments, in the order given; ``"dynamics"`` is required.

        :param observation_space: the observation space the policy sees
        :param action_space: the action space
        :param parts: ``{part name: keyword arguments}``
        """
        if "dynamics" not in parts:
            raise ValueError(f"A world model needs a 'dynamics' part, got {', '.join(parts) or 'none'}.")
        built = {name: get_part_class(name)(observation_space, action_space, **kwargs) for name, kwargs in parts.items()}
        dynamics = built.pop("dynamics")
        return cls(dynamics, list(built.values()))  # type: ignore[arg-type]

    # --- the parts ------------------------------------------------------------------------------------------------

    @property
    def dynamics(self) -> DynamicsPart:
        """The dynamics part."""
        return self.parts["dynamics"]  # type: ignore[return-value]

    def part(self, name: str) -> WorldModelPart | None:
        """The part of that name, or ``None``."""
        return self.parts[name] if name in self.parts else None  # type: ignore[return-value]

    @property
    def reward(self) -> RewardPart | None:
        """The reward part, or ``None``."""
        return self.part(RewardPart.name)  # type: ignore[return-value]

    @property
    def novelty(self) -> NoveltyPart | None:
        """The novelty part, or ``None``."""
        return self.part(NoveltyPart.name)  # type: ignore[return-value]

    @property
    def termination(self) -> TerminationPart | None:
        """The termination part, or ``None``."""
        return self.part(TerminationPart.name)  # type: ignore[return-value]

    @property
    def policy_prior(self) -> PolicyPriorPart | None:
        """The policy-prior part, or ``None``."""
        return self.part(PolicyPriorPart.name)  # type: ignore[return-value]

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        """Every part's optimizers, named ``<part>.<optimizer>``."""
        return {f"{name}.{key}": opt for name, part in self.parts.items() for key, opt in part.optimizers().items()}

    def scheduled_optimizers(self) -> list[th.optim.Optimizer]:
        """The optimizers that follow the algorithm's learning-rate schedule."""
        return [opt for part in self.parts.values() if part.follows_learning_rate for opt in part.optimizers().values()]

    # --- planning -------------------------------------------------------------------------------------------------

    def imagine(self, obs: th.Tensor, plans: th.Tensor) -> Imagination:
        """Unroll ``plans`` ``(B, P, N, A)`` from ``obs`` ``(B, obs_dim)`` (see :class:`Imagination`)."""
        return self.imagination_of(obs, plans, self.dynamics.imagine(obs, plans))

    def imagination_of(self, obs: th.Tensor, plans: th.Tensor, states: th.Tensor) -> Imagination:
        """What the world model predicts along ``plans`` ``(B, P, N, A)`` from ``obs`` ``(B, obs_dim)``, given the
        states ``(*K, B, P, N, obs_dim)`` they lead to (from :meth:`imagine`, or a closed-loop unroll of a policy):
        the rewards and terminations of the other parts."""
        rewards = None
        if self.reward is not None:
            start = obs[:, None, None, :].expand(*states.shape[:-2], 1, obs.shape[-1])  # s_0 of every plan
            previous = th.cat((start, states[..., :-1, :]), dim=-2)
            rewards = self.reward(previous, plans, states)
        termination = self.termination
        if termination is None or not termination.is_active:
            return Imagination(states, rewards)
        return Imagination(states, rewards, *termination(states))

    # --- learning -------------------------------------------------------------------------------------------------

    def shape_batch(self, replay_data: ReplayBufferSamples, clock: PhaseClock | None = None) -> ReplayBufferSamples:
        """The critic's minibatch as every part shapes it, in turn (each timed under its name on ``clock``)."""
        for name, part in self.parts.items():
            if type(part).shape_batch is not WorldModelPart.shape_batch:
                with _phase(clock, name):
                    replay_data = part.shape_batch(replay_data)
        return replay_data

    def update(
        self,
        replay_buffer: ReplayBuffer,
        batches: list[ReplayBufferSamples],
        context: FitContext,
        clock: PhaseClock | None = None,
    ) -> None:
        """
        Every fit of one update of the algorithm: each part learns from the critic's minibatches ``batches``, then from
        ``replay_buffer`` when its schedule says so. Each part's time goes to ``clock`` under its name.
        """
        learning = {name: part for name, part in self.parts.items() if part.learns}
        for name, part in learning.items():
            if type(part).fit_batches is not WorldModelPart.fit_batches:
                with _phase(clock, name):
                    part.fit_batches(batches, context)
        for name, part in learning.items():
            if type(part).fit_replay is not WorldModelPart.fit_replay:
                with _phase(clock, name):
                    part.fit_replay(replay_buffer, context)

    def pretrain(self, replay_buffer: ReplayBuffer, context: FitContext, clock: PhaseClock | None = None) -> dict[str, float]:
        """The dynamics model's first fit (:meth:`DynamicsPart.pretrain`)."""
        with _phase(clock, self.dynamics.name):
            return self.dynamics.pretrain(replay_buffer, context)


def _phase(clock: PhaseClock | None, name: str) -> Any:
    return nullcontext() if clock is None else clock.phase(name)
