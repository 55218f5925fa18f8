"""The shared base of the learned dynamics models: normalised deltas, projection onto the observation manifold, losses
and the model file."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_pip.common.checks import check_bool
from sb3_pip.common.dynamics.base import BoxModule, step_by_step
from sb3_pip.common.dynamics.model_file import read_dynamics_file, write_dynamics_file


def _affine(x: th.Tensor, weight: th.Tensor, shift: th.Tensor) -> th.Tensor:
    """``x @ weight + shift`` in one fused product: ``weight`` ``(in, out)`` with ``x`` ``(M, in)``, or
    ``(n_members, in, out)`` with ``x`` ``(M, in)`` (shared by the members) or ``(n_members, M, in)``."""
    if weight.dim() == 2:
        return th.addmm(shift, x, weight)
    if x.dim() == 2:
        x = x.expand(weight.shape[0], *x.shape)
    return th.baddbmm(shift, x, weight)


def check_angle_pairs(angle_pairs: Sequence[Sequence[int]], obs_dim: int) -> tuple[tuple[int, int], ...]:
    """
    Validate ``(cos, sin)`` index pairs of an observation of ``obs_dim`` dimensions.

    :param angle_pairs: pairs of observation indices holding the cosine and sine of one angle
    :param obs_dim: observation size
    :return: the pairs as a tuple of int tuples
    """
    try:
        pairs = tuple((int(c), int(s)) for c, s in angle_pairs)
    except (TypeError, ValueError) as error:
        raise ValueError(
            f"angle_pairs must be a sequence of (cos_index, sin_index) pairs, e.g. ((0, 1),), got {angle_pairs!r}."
        ) from error
    used = [i for pair in pairs for i in pair]
    if any(not 0 <= i < obs_dim for i in used):
        raise ValueError(f"angle_pairs={pairs} has an index outside the {obs_dim} observation dimensions: fix the indices.")
    if len(set(used)) != len(used):
        raise ValueError(f"angle_pairs={pairs} uses an observation index twice: each index may belong to one pair only.")
    return pairs


class DeltaDynamics(BoxModule):
    """
    Base of the learned models: networks on normalised ``(obs, action)`` that predict the normalised change of
    observation. Subclasses provide the network (:meth:`_net_forward`); everything else is shared: normaliser
    statistics (buffers, saved with the weights), the projection of predictions back onto the observation manifold,
    the losses and the model file. They are trainable models of the contract of :mod:`sb3_pip.common.dynamics.base`,
    fitted by :class:`~sb3_pip.common.dynamics.DynamicsTrainer`.

    ``forward(obs, action)`` returns ``obs + delta`` in observation units; then each ``(cos, sin)`` pair of
    ``angle_pairs`` is renormalised to unit length and, last, the prediction is clamped to the observation box
    (multi-step predictions of a learned model otherwise drift out of the region the critic was trained on, and the
    planner exploits the critic there).

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param clip_to_observation_space: clamp each prediction to the finite bounds of ``observation_space``
    :param angle_pairs: ``(cos_index, sin_index)`` pairs of observation dimensions that encode an angle; each predicted
        pair is put back on the unit circle (e.g. ``((0, 1),)`` for the pendulum's ``(cos th, sin th, th_dot)``)
    """

    #: name of the model in ``PIP(dynamics_model=...)`` and in saved files
    kind: ClassVar[str] = ""
    #: whether :meth:`forward` returns one prediction per member, ``(n_members, batch, obs_dim)``
    is_ensemble: ClassVar[bool] = False
    #: the most rows :meth:`rollout` unrolls with the fused products (on the project's CPU machine they were faster
    #: for one env's swarm of 250 rows and slower for 64 envs' 3,200)
    fused_rollout_rows: ClassVar[int] = 1024

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        clip_to_observation_space: bool = True,
        angle_pairs: Sequence[Sequence[int]] = (),
    ) -> None:
        super().__init__(observation_space, action_space)
        self.clip_to_observation_space = check_bool(clip_to_observation_space, "clip_to_observation_space")
        self.angle_pairs = check_angle_pairs(angle_pairs, self.obs_dim)
        for name, dim in (("obs", self.obs_dim), ("act", self.act_dim), ("delta", self.obs_dim)):
            self.register_buffer(f"{name}_mean", th.zeros(dim))
            self.register_buffer(f"{name}_std", th.ones(dim))
        low = np.where(np.isfinite(observation_space.low), observation_space.low, -np.inf).astype(np.float32)
        high = np.where(np.isfinite(observation_space.high), observation_space.high, np.inf).astype(np.float32)
        self.register_buffer("obs_low", th.as_tensor(low))
        self.register_buffer("obs_high", th.as_tensor(high))
        # Whether the model has been fitted (saved with the weights, so a loaded model is not pretrained again).
        self.register_buffer("fitted", th.zeros((), dtype=th.bool))
        # Rebuilt from `angle_pairs` (a constructor argument), so not part of the state dict.
        pairs = th.as_tensor(self.angle_pairs, dtype=th.long).reshape(-1, 2)
        self.register_buffer("_cos_index", pairs[:, 0].clone(), persistent=False)
        self.register_buffer("_sin_index", pairs[:, 1].clone(), persistent=False)

    @property
    def n_members(self) -> int:
        """Number of independent models (1 for a single network)."""
        return 1

    # --- prediction -----------------------------------------------------------------------------------------------

    def _net_forward(self, x: th.Tensor) -> th.Tensor:
        """The network on normalised inputs ``(..., obs_dim + act_dim)``: the normalised deltas."""
        raise NotImplementedError

    def _inputs(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        lead = th.broadcast_shapes(obs.shape[:-1], action.shape[:-1])
        obs_n = ((obs - self.obs_mean) / self.obs_std).expand(*lead, self.obs_dim)
        act_n = ((action - self.act_mean) / self.act_std).expand(*lead, self.act_dim)
        return th.cat((obs_n, act_n), dim=-1)

    def _normalised_delta(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        return self._net_forward(self._inputs(obs, action))

    def project(self, next_obs: th.Tensor) -> th.Tensor:
        """Put predicted observations back on the observation manifold: angle pairs on the unit circle, then the box."""
        if self.angle_pairs:
            cos, sin = next_obs[..., self._cos_index], next_obs[..., self._sin_index]
            norm = th.sqrt(cos * cos + sin * sin).clamp_min(1e-6)
            next_obs = next_obs.index_copy(-1, self._cos_index, cos / norm).index_copy(-1, self._sin_index, sin / norm)
        if self.clip_to_observation_space:
            next_obs = th.maximum(th.minimum(next_obs, self.obs_high), self.obs_low)
        return next_obs

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        next_obs = obs + self._normalised_delta(obs, action) * self.delta_std + self.delta_mean
        return self.project(next_obs)

    def affine_layers(self) -> list[tuple[th.Tensor, th.Tensor]] | None:
        """
        The network of :meth:`_net_forward` as affine layers with the activation between them, for :meth:`rollout`:
        ``(weight, bias)`` pairs with ``x @ weight + bias`` (``weight`` ``(in, out)``, or ``(n_members, in, out)`` for
        an ensemble), or ``None`` where the network is not such a stack (then :meth:`rollout` calls :meth:`forward`).
        """
        return None

    def hidden_activation(self, x: th.Tensor) -> th.Tensor:
        """The activation between the :meth:`affine_layers`."""
        raise NotImplementedError

    def rollout(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        The states that :meth:`forward` applied step after step gives: ``obs`` ``(M, obs_dim)``, ``actions``
        ``(M, N, act_dim)`` -> ``(M, N, obs_dim)``, or ``(n_members, M, N, obs_dim)`` for an ensemble (each member
        unrolls its own states).

        The same numbers as the loop, in fewer operations: the normalisers are folded into the first and last layers
        once per call, and the action part of the first layer is computed for all ``N`` steps in one product. That
        pays off for small batches, where the cost is the number of operations; past :attr:`fused_rollout_rows` rows,
        where the products themselves dominate, the loop is used.
        """
        layers = self.affine_layers()
        if layers is None or obs.shape[0] > self.fused_rollout_rows:
            return step_by_step(self, obs, actions)
        weights, biases = [weight for weight, _ in layers], [bias for _, bias in layers]
        # the output normaliser into the last layer: (h @ W + b) * std + mean == h @ (W * std) + (b * std + mean)
        weights[-1], biases[-1] = weights[-1] * self.delta_std, biases[-1] * self.delta_std + self.delta_mean
        # the input normaliser into the first: ((x - mean) / std) @ W == x @ (W / std) - ((mean / std) @ W)
        obs_part, act_part = weights[0][..., : self.obs_dim, :], weights[0][..., self.obs_dim :, :]
        obs_weight, act_weight = obs_part / self.obs_std[:, None], act_part / self.act_std[:, None]
        obs_shift = (self.obs_mean / self.obs_std).unsqueeze(0) @ obs_part  # (1, out) or (n_members, 1, out)
        first_bias = biases[0] - obs_shift - (self.act_mean / self.act_std).unsqueeze(0) @ act_part
        batch, n_steps, _ = actions.shape
        # the action half of the first layer, for every step at once, step-major so that each step's rows are
        # contiguous: (*K, N, M, out)
        act_terms = actions.transpose(0, 1).reshape(n_steps * batch, -1) @ act_weight + first_bias
        act_terms = act_terms.reshape(*act_terms.shape[:-2], n_steps, batch, -1)
        states, state = [], obs
        for step in range(n_steps):
            out = _affine(state, obs_weight, act_terms[..., step, :, :])
            for weight, bias in zip(weights[1:], biases[1:], strict=True):
                out = _affine(self.hidden_activation(out), weight, bias)
            state = self.project(state + out)
            states.append(state)
        return th.stack(states, dim=-2)

    # --- training contract ----------------------------------------------------------------------------------------

    def member_losses(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        """Mean squared error in normalised delta space of each member, ``(n_members,)``."""
        target = (next_obs - obs - self.delta_mean) / self.delta_std
        error = (self._normalised_delta(obs, action) - target).pow(2)
        if self.is_ensemble:
            return error.reshape(self.n_members, -1).mean(dim=1)
        return error.mean().reshape(1)

    def loss(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        """Mean squared error in normalised delta space (the training loss; averaged over the members)."""
        return self.member_losses(obs, action, next_obs).mean()

    @th.no_grad()
    def set_normalizer(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> None:
        """Set the normaliser statistics from a data set of transitions."""
        for name, data in (("obs", obs), ("act", action), ("delta", next_obs - obs)):
            getattr(self, f"{name}_mean").copy_(data.mean(dim=0))
            getattr(self, f"{name}_std").copy_(data.std(dim=0).clamp_min(1e-6) if len(data) > 1 else th.ones_like(data[0]))

    # --- persistence ----------------------------------------------------------------------------------------------

    def constructor_kwargs(self) -> dict[str, Any]:
        return {
            **super().constructor_kwargs(),
            "clip_to_observation_space": self.clip_to_observation_space,
            "angle_pairs": self.angle_pairs,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Save weights, normaliser statistics and constructor arguments to one file of plain data and tensors
        (:mod:`~sb3_pip.common.dynamics.model_file`), read back by :func:`~sb3_pip.common.dynamics.load_dynamics`;
        written whole or not at all (a kill during the save leaves the previous file)."""
        write_dynamics_file(path, self.kind, self.constructor_kwargs(), self.state_dict())

    @classmethod
    def from_file_data(cls, data: dict[str, Any], device: th.device | str = "cpu", path: Any = None) -> DeltaDynamics:
        """The model of this class held by ``data``, the content of a model file (``read_dynamics_file``)."""
        source = "the dynamics file" if path is None else repr(os.fspath(path))
        try:
            model = cls(**data["kwargs"])
        except TypeError as error:
            raise ValueError(f"The constructor arguments in {source} do not fit {cls.__name__}: {error}.") from error
        try:
            model.load_state_dict(data["state_dict"])
        except RuntimeError as error:
            raise ValueError(f"The weights in {source} do not fit the {cls.__name__} they describe: {error}") from error
        return model.to(device)

    @classmethod
    def load(cls, path: str | os.PathLike, device: th.device | str = "cpu", allow_pickle: bool = False) -> DeltaDynamics:
        """Load a model of this class written by :meth:`save` (one of any kind:
        :func:`~sb3_pip.common.dynamics.load_dynamics`; ``allow_pickle`` as there)."""
        data = read_dynamics_file(path, device, allow_pickle)
        if data["kind"] != cls.kind:
            raise ValueError(
                f"{os.fspath(path)!r} holds a {data['kind']!r} dynamics model, not a {cls.__name__}: load it with "
                "sb3_pip.common.dynamics.load_dynamics()."
            )
        return cls.from_file_data(data, device, path)
