"""An ensemble of K dynamics MLPs evaluated as one batched module (one batched matrix product per layer)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any, ClassVar

import torch as th
from gymnasium import spaces
from torch import nn

from sb3_pip.common.dynamics.delta import DeltaDynamics


class EnsembleDynamics(DeltaDynamics):
    """
    ``n_members`` independent MLPs on normalised ``(obs, action)`` that predict the normalised change of observation,
    held as batched weight tensors ``(n_members, in, out)`` and evaluated with one ``torch.baddbmm`` per layer (no
    Python loop over members). Each member has its own initialisation and, when
    :class:`~sb3_pip.common.dynamics.DynamicsTrainer` fits it, its own bootstrap resample of the training data,
    so their disagreement measures the model's uncertainty (PETS, MBPO). Normalisation (shared by the members), angle
    pairs and the clamp to the observation box are those of :class:`~sb3_pip.common.dynamics.LearnedDynamics`.

    ``forward(obs, action)`` returns the prediction of every member, ``(n_members, batch, obs_dim)``: ``obs`` and
    ``action`` are either ``(batch, dim)`` (the same input for all members) or ``(n_members, batch, dim)`` (each member
    its own, e.g. its own imagined state when unrolling a plan).

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param n_members: number of models ``K``, >= 1
    :param net_arch: hidden layer sizes of each member
    :param activation_fn: activation of the hidden layers
    :param clip_to_observation_space: clamp each prediction to the finite bounds of ``observation_space``
    :param angle_pairs: ``(cos_index, sin_index)`` pairs of observation dimensions put back on the unit circle after
        each prediction (``()``: none)
    """

    kind: ClassVar[str] = "ensemble"
    is_ensemble: ClassVar[bool] = True

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        n_members: int = 5,
        net_arch: list[int] | tuple[int, ...] = (256, 256),
        activation_fn: type[nn.Module] = nn.ReLU,
        clip_to_observation_space: bool = True,
        angle_pairs: Sequence[Sequence[int]] = (),
    ) -> None:
        if isinstance(n_members, bool) or int(n_members) != n_members or n_members < 1:
            raise ValueError(f"n_members must be an int >= 1, got {n_members!r}: e.g. dynamics_kwargs=dict(n_members=5).")
        super().__init__(observation_space, action_space, clip_to_observation_space, angle_pairs)
        self._n_members = int(n_members)
        self.set_hidden_layers(net_arch, activation_fn)
        sizes = [self.obs_dim + self.act_dim, *self.net_arch, self.obs_dim]
        self.weights = nn.ParameterList(nn.Parameter(th.empty(self._n_members, i, o)) for i, o in itertools.pairwise(sizes))
        self.biases = nn.ParameterList(nn.Parameter(th.empty(self._n_members, 1, o)) for o in sizes[1:])
        self.activation = activation_fn()
        self.reset_parameters()

    @property
    def n_members(self) -> int:
        return self._n_members

    @th.no_grad()
    def reset_parameters(self) -> None:
        """Independent initialisation of every member, as ``nn.Linear``'s: ``U(-1/sqrt(in), 1/sqrt(in))``."""
        for weight, bias in zip(self.weights, self.biases, strict=True):
            bound = 1.0 / math.sqrt(weight.shape[1])
            weight.uniform_(-bound, bound)
            bias.uniform_(-bound, bound)

    def _net_forward(self, x: th.Tensor) -> th.Tensor:
        """``x`` ``(batch, in)`` (shared by the members) or ``(n_members, *batch, in)`` -> ``(n_members, *batch, out)``."""
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self._n_members, *x.shape)
        if x.shape[0] != self._n_members:
            raise ValueError(
                f"EnsembleDynamics got inputs of shape {tuple(x.shape)}: pass (batch, dim) or "
                f"({self._n_members}, batch, dim) tensors."
            )
        lead = x.shape[1:-1]
        h = x.reshape(self._n_members, -1, x.shape[-1])
        last = len(self.weights) - 1
        for i, (weight, bias) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = th.baddbmm(bias, h, weight)
            if i < last:
                h = self.activation(h)
        return h.reshape(self._n_members, *lead, h.shape[-1])

    def affine_layers(self) -> list[tuple[th.Tensor, th.Tensor]] | None:
        if type(self)._net_forward is not EnsembleDynamics._net_forward:
            return None  # a subclass with a network of its own
        return list(zip(self.weights, self.biases, strict=True))

    def hidden_activation(self, x: th.Tensor) -> th.Tensor:
        return th.relu_(x) if type(self.activation) is nn.ReLU else self.activation(x)  # x is a fresh product

    def constructor_kwargs(self) -> dict[str, Any]:
        return {
            **super().constructor_kwargs(),
            "n_members": self._n_members,
            "net_arch": self.net_arch,
            "activation_fn": self.activation_fn,
        }
