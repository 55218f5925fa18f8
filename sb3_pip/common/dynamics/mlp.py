"""The learned dynamics model of the paper: one MLP predicting normalised changes of observation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_pip.common.dynamics.delta import DeltaDynamics


class LearnedDynamics(DeltaDynamics):
    """
    An MLP on normalised ``(obs, action)`` that predicts the normalised change of observation.

    ``forward(obs, action)`` returns ``obs + delta`` in observation units, with angle pairs put back on the unit circle
    and, optionally, clamped to the observation box (see :class:`~sb3_pip.common.dynamics.DeltaDynamics`).
    Normaliser statistics are buffers, so they are saved with the weights.

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param net_arch: hidden layer sizes
    :param activation_fn: activation of the hidden layers
    :param clip_to_observation_space: clamp each prediction to the finite bounds of ``observation_space``
    :param angle_pairs: ``(cos_index, sin_index)`` pairs of observation dimensions put back on the unit circle after
        each prediction (``()``: none)
    """

    kind: ClassVar[str] = "learned"

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        net_arch: list[int] | tuple[int, ...] = (256, 256),
        activation_fn: type[nn.Module] = nn.ReLU,
        clip_to_observation_space: bool = True,
        angle_pairs: Sequence[Sequence[int]] = (),
    ) -> None:
        super().__init__(observation_space, action_space, clip_to_observation_space, angle_pairs)
        self.set_hidden_layers(net_arch, activation_fn)
        self.net = self.make_mlp(self.obs_dim + self.act_dim, self.obs_dim)

    def _net_forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)

    def affine_layers(self) -> list[tuple[th.Tensor, th.Tensor]] | None:
        if type(self)._net_forward is not LearnedDynamics._net_forward:
            return None  # a subclass with a network of its own
        return [(module.weight.T, module.bias) for module in self.net if isinstance(module, nn.Linear)]

    def hidden_activation(self, x: th.Tensor) -> th.Tensor:
        activation = self.net[1]  # create_mlp: Linear, activation, Linear, ...
        return th.relu_(x) if type(activation) is nn.ReLU else activation(x)  # x is a fresh product: in place is safe

    def constructor_kwargs(self) -> dict[str, Any]:
        return {**super().constructor_kwargs(), "net_arch": self.net_arch, "activation_fn": self.activation_fn}
