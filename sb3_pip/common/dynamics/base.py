"""
The contract every dynamics model honours, and its check.

A dynamics model is a ``torch.nn.Module`` ``M(s, a) -> s'`` that the planner unrolls. Learned, perfect and
user-supplied models all follow these rules:

**Prediction.** ``model(obs, action)`` maps batched float tensors ``obs`` ``(batch, obs_dim)`` and ``action``
``(batch, act_dim)`` (actions in the environment's units) to the next observations ``(batch, obs_dim)``. The planner
calls it without gradients, on the policy's device.

**Ensembles.** A model whose class attribute ``is_ensemble`` is ``True`` also has an int ``n_members`` and returns one
prediction per member, ``(n_members, batch, obs_dim)``. Its inputs are either ``(batch, dim)`` (the same for every
member) or ``(n_members, batch, dim)`` (each member its own, e.g. its own imagined state while a plan is unrolled);
``action`` may stay ``(batch, act_dim)`` when ``obs`` has the members' dimension.

**Training.** A model that defines ``loss`` is trainable: PIP fits it with a
:class:`~sb3_pip.common.dynamics.DynamicsTrainer`, on the random-exploration data and, if asked, online. It
must then provide everything the trainer uses (``TRAINABLE_MEMBERS``):

* ``loss(obs, action, next_obs)``: the scalar tensor to minimise. An ensemble gets ``(n_members, batch, dim)`` inputs,
  each member its own rows (its bootstrap resample), and returns the mean over the members;
* ``fitted``: a 0-d bool tensor buffer, ``True`` once the model is fitted; the trainer sets it, and since it is saved
  with the weights a loaded model is not pretrained again;
* ``set_normalizer(obs, action, next_obs)``: set input and output statistics from the training data before the first
  fit (may do nothing);
* parameters to train;
* for an ensemble also ``member_losses(obs, action, next_obs)``, the loss of each member ``(n_members,)``, and
  parameters whose first dimension indexes the members (early stopping keeps each member's best weights).

A model without ``loss`` is fixed: used as it is, never trained.

**Unrolling (optional).** A model may define ``rollout(obs, actions)``: ``obs`` ``(batch, obs_dim)`` and a sequence
of actions ``(batch, N, act_dim)`` to the states that ``forward`` applied step after step gives, ``(batch, N,
obs_dim)`` (an ensemble: ``(n_members, batch, N, obs_dim)``), computed faster. Without it the planner calls
``forward`` once per step (:func:`unroll`).

**Saving.** The learned models (:class:`~sb3_pip.common.dynamics.DeltaDynamics`) also write themselves to one
file, ``save(path)``, which :func:`~sb3_pip.common.dynamics.load_dynamics` reads back. Any model travels
inside a saved PIP.

:func:`~sb3_pip.common.dynamics.check_dynamics_module` checks a user's module against this contract when PIP is built.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import create_mlp
from torch import nn

from sb3_pip.common.checks import check_activation, check_layers

#: a batched transition function ``(obs, action) -> next_obs`` on torch tensors
Transition = Callable[[th.Tensor, th.Tensor], th.Tensor]

#: what a trainable model (one that defines ``loss``) provides besides ``forward``, with the expected form
TRAINABLE_MEMBERS: dict[str, str] = {
    "loss": "loss(obs, action, next_obs) -> scalar tensor",
    "fitted": "fitted, a 0-d bool tensor buffer (register_buffer('fitted', torch.zeros((), dtype=torch.bool)))",
    "set_normalizer": "set_normalizer(obs, action, next_obs)",
}
#: what a trainable ensemble provides on top of ``TRAINABLE_MEMBERS``
TRAINABLE_ENSEMBLE_MEMBERS: dict[str, str] = {
    "member_losses": "member_losses(obs, action, next_obs) -> (n_members,) tensor",
}


def step_by_step(model: nn.Module, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """
    Unroll ``actions`` ``(batch, N, act_dim)`` from ``obs`` ``(batch, obs_dim)`` with one ``model(state, action)``
    call per step: ``(batch, N, obs_dim)``, or ``(n_members, batch, N, obs_dim)`` for an ensemble (after the first
    step each member goes on from its own prediction).
    """
    states, state = [], obs
    for step in range(actions.shape[1]):
        state = model(state, actions[:, step])
        states.append(state)
    return th.stack(states, dim=-2)


def unroll(model: nn.Module, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """The model's own ``rollout`` where it has one, else :func:`step_by_step` (same arguments and result)."""
    rollout = getattr(model, "rollout", None)
    return rollout(obs, actions) if callable(rollout) else step_by_step(model, obs, actions)


def is_trainable(module: nn.Module) -> bool:
    """Whether ``module`` is a trainable dynamics model: it defines ``loss``."""
    return callable(getattr(module, "loss", None))


def is_ensemble(module: nn.Module) -> bool:
    """Whether ``module`` returns one prediction per member, ``(n_members, batch, obs_dim)``."""
    return bool(getattr(module, "is_ensemble", False))


def n_members(module: nn.Module) -> int:
    """Number of members of an ensemble, 1 for any other model."""
    return int(getattr(module, "n_members", 1)) if is_ensemble(module) else 1


def missing_members(module: nn.Module) -> list[str]:
    """What ``module`` lacks of the contract (the expected form of each missing member; empty when it complies)."""
    missing = []
    ensemble = is_ensemble(module)
    if ensemble:
        size = getattr(module, "n_members", None)
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            missing.append("n_members, an int >= 1 (is_ensemble is True)")
    if not is_trainable(module):
        return missing
    required = {**TRAINABLE_MEMBERS, **(TRAINABLE_ENSEMBLE_MEMBERS if ensemble else {})}
    for name, form in required.items():
        if name == "fitted":
            fitted = dict(module.named_buffers(recurse=False)).get("fitted")
            if fitted is None or fitted.dtype != th.bool or fitted.dim() != 0:
                missing.append(form)
        elif not callable(getattr(module, name, None)):
            missing.append(form)
    parameters = list(module.parameters())
    if not parameters:
        missing.append("parameters to train")
    elif ensemble and not missing and any(p.dim() == 0 or p.shape[0] != module.n_members for p in parameters):
        missing.append(f"parameters whose first dimension indexes the {module.n_members} members")
    return missing


def check_dynamics_module(module: Any, observation_space: spaces.Box, action_space: spaces.Box) -> None:
    """
    Check a user-supplied dynamics model against the contract (module docstring): the members it must define, then
    the output shape on a small batch of samples of the two spaces.

    :param module: the candidate model
    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :raises ValueError: naming what is missing, what shape was returned instead of which, or non-finite outputs
    """
    if not isinstance(module, nn.Module):
        raise ValueError(f"A dynamics model must be a torch.nn.Module, got {type(module).__name__}.")
    name = type(module).__name__
    missing = missing_members(module)
    if missing:
        role = "defines loss(), so PIP trains it, but" if is_trainable(module) else "is an ensemble but"
        raise ValueError(
            f"The dynamics module {name} {role} lacks: {'; '.join(missing)}. Add them (see sb3_pip.common.dynamics.base)"
            + (", or remove loss() to use it as a fixed model." if is_trainable(module) else ".")
        )
    obs = th.as_tensor(np.stack([observation_space.sample() for _ in range(2)]), dtype=th.float32)
    act = th.as_tensor(np.stack([action_space.sample() for _ in range(2)]), dtype=th.float32)
    device = next((p.device for p in module.parameters()), th.device("cpu"))
    obs, act = obs.to(device), act.to(device)
    ensemble = is_ensemble(module)
    expected = (module.n_members, *obs.shape) if ensemble else tuple(obs.shape)
    out = _call(module, obs, act)
    _check_shape(name, out, expected, f"obs {tuple(obs.shape)}")
    _check_finite(name, out)
    if ensemble:  # each member continues from its own state
        again = _call(module, out, act)
        _check_shape(name, again, expected, f"obs {expected} (one state per member)")
        _check_finite(name, again)


def _check_finite(name: str, out: th.Tensor) -> None:
    if not bool(th.isfinite(out).all()):
        raise ValueError(
            f"dynamics_model module {name} returned non-finite next observations (NaN or inf) for samples of the "
            "observation and action spaces: the planner would score every plan through it as -inf. Fix the module "
            "(e.g. clamp its outputs to the observation space)."
        )


def _call(module: nn.Module, obs: th.Tensor, act: th.Tensor) -> Any:
    try:
        with th.no_grad():
            return module(obs, act)
    except Exception as error:  # the message depends on the user's module
        raise ValueError(
            f"dynamics_model module failed on an (obs, action) batch of shapes {tuple(obs.shape)}, {tuple(act.shape)}: "
            f"{error}. It must map (batch, obs_dim) and (batch, act_dim) tensors to (batch, obs_dim)."
        ) from error


def _check_shape(name: str, out: Any, expected: tuple[int, ...], given: str) -> None:
    if isinstance(out, th.Tensor) and tuple(out.shape) == expected:
        return
    shape = tuple(out.shape) if isinstance(out, th.Tensor) else type(out).__name__
    what = "(n_members, batch, obs_dim)" if len(expected) == 3 else "the same shape (batch, obs_dim)"
    raise ValueError(
        f"dynamics_model module {name} returned {shape} for {given}: it must return next observations of {what}, "
        f"here {expected}."
    )


class BoxModule(nn.Module):
    """
    Base of the networks on observations and actions of two 1-D ``Box`` spaces (the learned dynamics models, the
    reward model): keeps the spaces and their sizes, and gives the constructor arguments that rebuild the module
    around a saved state dict.

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    """

    def __init__(self, observation_space: spaces.Box, action_space: spaces.Box) -> None:
        super().__init__()
        for name, space in (("observation_space", observation_space), ("action_space", action_space)):
            if not isinstance(space, spaces.Box) or len(space.shape) != 1:
                raise ValueError(f"{type(self).__name__} needs a 1-D Box {name}, got {space!r}.")
        self.observation_space = observation_space
        self.action_space = action_space
        self.obs_dim = int(np.prod(observation_space.shape))
        self.act_dim = int(np.prod(action_space.shape))

    def set_hidden_layers(self, net_arch: Any, activation_fn: Any, kwargs_name: str = "") -> None:
        """
        Check and keep the hidden layers of the module's network(s) as ``net_arch`` and ``activation_fn``, with a
        ``ValueError`` naming the argument (``kwargs_name``: the keyword dict it was passed in, e.g.
        ``"reward_model_kwargs"``).
        """
        prefix = f"{kwargs_name} " if kwargs_name else ""
        self.net_arch = check_layers(net_arch, f"{prefix}net_arch")
        self.activation_fn = check_activation(activation_fn, f"{prefix}activation_fn")

    def make_mlp(self, in_dim: int, out_dim: int) -> nn.Sequential:
        """An MLP ``in_dim -> net_arch -> out_dim`` with ``activation_fn`` between layers (SB3's ``create_mlp``)."""
        return nn.Sequential(*create_mlp(in_dim, out_dim, self.net_arch, self.activation_fn))

    def constructor_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of the constructor that built this module (subclasses add their own)."""
        return {"observation_space": self.observation_space, "action_space": self.action_space}
