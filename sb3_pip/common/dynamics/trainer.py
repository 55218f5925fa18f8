"""
:class:`DynamicsTrainer`: fits a trainable dynamics model (the contract of :mod:`sb3_pip.common.dynamics.base`) on
transitions, by a fixed number of epochs (pretraining) or with a held-out split and early stopping (online updates),
and feeds it from an SB3 replay buffer on PIP's schedule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from torch import nn

from sb3_pip.common.checks import check_int_arg, check_real, non_finite_rows
from sb3_pip.common.dynamics.base import is_ensemble, n_members

#: fractional parts of ``i * (golden ratio - 1)`` are evenly spread over [0, 1) for every prefix of ``i = 0, 1, ...``
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: rows of a validation set evaluated at once (bounds the memory of the activations)
_VALIDATION_CHUNK = 8192


def held_out_split(n: int, validation_fraction: float, device: th.device | str = "cpu") -> tuple[th.Tensor, th.Tensor]:
    """
    Deterministic train/validation split of ``n`` transitions kept in arrival order (a replay buffer's order).

    Transition ``i`` is held out when the fractional part of ``i * 0.618...`` is below ``validation_fraction``: the
    held-out transitions are spread evenly over the buffer, about ``validation_fraction`` of any stretch of it, and a
    transition keeps its role as the buffer grows, so data held out once is never trained on later (an honest
    validation loss for online updates). Nothing is held out with fewer than 10 transitions.

    :param n: number of transitions
    :param validation_fraction: share held out, in ``[0, 1)``
    :param device: device of the returned index tensors
    :return: ``(train_indices, validation_indices)``
    """
    if not 0.0 <= validation_fraction < 1.0:
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction}.")
    index = th.arange(n, dtype=th.float64)
    held = th.remainder(index * _GOLDEN, 1.0) < validation_fraction
    if n < 10 or bool(held.all()):
        held = th.zeros(n, dtype=th.bool)
    positions = th.arange(n)
    return positions[~held].to(device), positions[held].to(device)


def unscale_actions(actions: th.Tensor, action_space: spaces.Box) -> th.Tensor:
    """Replay-buffer actions (scaled to ``[-1, 1]`` by SB3) back to the environment's units."""
    low = th.as_tensor(action_space.low, device=actions.device, dtype=actions.dtype)
    high = th.as_tensor(action_space.high, device=actions.device, dtype=actions.dtype)
    return low + 0.5 * (actions + 1.0) * (high - low)


def replay_transitions(
    buffer: ReplayBuffer, action_space: spaces.Box, device: th.device | str = "cpu"
) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    """All transitions in a replay buffer as ``(obs, action, next_obs)`` tensors, actions in the environment's units."""
    size = buffer.buffer_size if buffer.full else buffer.pos
    obs = buffer.observations[:size].reshape(-1, buffer.obs_shape[0])
    next_obs = buffer.next_observations[:size].reshape(-1, buffer.obs_shape[0])
    actions = buffer.actions[:size].reshape(-1, buffer.action_dim)
    to = lambda array: th.as_tensor(array, dtype=th.float32, device=device)  # noqa: E731
    return to(obs), unscale_actions(to(actions), action_space), to(next_obs)


def check_finite_transitions(obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> None:
    """A ``ValueError`` naming the first of ``obs``, ``action``, ``next_obs`` that holds a NaN or infinite value (and
    its row): a fit on it would make every weight of the model NaN."""
    for name, data in (("observations", obs), ("actions", action), ("next observations", next_obs)):
        rows = non_finite_rows(data)
        if rows:
            row = rows[0]
            raise ValueError(
                f"The dynamics model's training data holds non-finite {name} (row {row} of {len(data)}: "
                f"{data[row].tolist()}): a fit on them would make its weights NaN. Remove them from the data (PIP "
                "keeps them out of its replay buffer, see skip_non_finite)."
            )


def _check_finite_loss(value: float, fit: str) -> None:
    if not math.isfinite(value):
        raise ValueError(
            f"The dynamics model's training loss became {value} in {fit}: its weights diverged. Lower "
            "dynamics_learning_rate, or scale the observations (a learned model predicts normalised changes, so "
            "observations of huge magnitude overflow)."
        )


def check_fit_settings(prefix: str = "", **settings: Any) -> None:
    """
    Check fit settings by name (the fields of :class:`FitSchedule`, or ``max_steps``); each error names one as
    ``prefix + name``.

    :raises ValueError: for a setting out of its range
    """
    for name, value in settings.items():
        if name == "validation_fraction":
            check_real(value, f"{prefix}{name}", 0.0, 1.0, high_open=True, hint=": the share held out, e.g. 0.1")
        elif name == "train_freq":
            check_int_arg(value, f"{prefix}{name}", 0, ": environment steps between online updates, 0: frozen")
        else:
            check_int_arg(value, f"{prefix}{name}", 1)


@dataclass(frozen=True)
class FitSchedule:
    """
    How a :class:`DynamicsTrainer` fits its model. PIP's ``dynamics_*`` arguments are these fields with a
    ``dynamics_`` prefix.

    :param epochs: passes over the training split in :meth:`DynamicsTrainer.fit`, >= 1
    :param batch_size: minibatch size, >= 1
    :param validation_fraction: share of the transitions held out (:func:`held_out_split`), in ``[0, 1)``
    :param train_freq: environment steps between two online updates (``0``: none, the model stays as pretrained)
    :param gradient_steps: most gradient steps of an online update, per update due, >= 1
    :param patience: an online update stops after this many validation checks without improvement, >= 1
    :param validation_interval: gradient steps between two validation checks of an online update, >= 1
    """

    epochs: int = 50
    batch_size: int = 256
    validation_fraction: float = 0.1
    train_freq: int = 0
    gradient_steps: int = 1
    patience: int = 5
    validation_interval: int = 10

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The settings' names, in order."""
        return tuple(field.name for field in fields(cls))

    @classmethod
    def checked(cls, prefix: str = "", **settings: Any) -> FitSchedule:
        """
        A schedule from settings by name (the others keep their defaults), each checked; errors name a setting as
        ``prefix + name``.

        :raises ValueError: for an unknown setting or one out of its range
        """
        unknown = sorted(set(settings) - set(cls.names()))
        if unknown:
            raise ValueError(
                f"Unknown dynamics fit setting(s) {', '.join(prefix + name for name in unknown)}: the settings are "
                f"{', '.join(prefix + name for name in cls.names())}."
            )
        check_fit_settings(prefix, **settings)
        return cls(**settings)


class DynamicsTrainer:
    """
    Fits a trainable dynamics model: :meth:`fit` for a fixed number of epochs over a data set (the pretraining),
    :meth:`fit_early_stopping` for an online update with a held-out split and early stopping; :meth:`pretrain` and
    :meth:`train_online` take the data from an SB3 replay buffer and keep the schedule of the online updates (every
    ``train_freq`` environment steps after the last fit).

    An ensemble (``is_ensemble``) is fitted member by member in one batched step: each member trains on its own
    bootstrap resample of the training split (drawn with replacement), and early stopping keeps each member's best
    weights.

    :param model: the model, with ``loss``, ``fitted`` and ``set_normalizer`` (:mod:`~sb3_pip.common.dynamics.base`)
    :param optimizer: optimizer over the model's parameters (``None``: Adam with ``learning_rate``)
    :param action_space: the environment's action space, to unscale replay-buffer actions (:meth:`pretrain`,
        :meth:`train_online`)
    :param learning_rate: learning rate of the Adam optimizer made when ``optimizer`` is ``None``
    :param schedule: the fit settings as a :class:`FitSchedule` already checked (instead of ``settings``)
    :param settings: the :class:`FitSchedule` by keyword (``epochs``, ``batch_size``, ``validation_fraction``,
        ``train_freq``, ``gradient_steps``, ``patience``, ``validation_interval``), checked; kept as :attr:`schedule`
    """

    def __init__(
        self,
        model: nn.Module,
        optimizer: th.optim.Optimizer | None = None,
        action_space: spaces.Box | None = None,
        learning_rate: float = 1e-3,
        schedule: FitSchedule | None = None,
        **settings: Any,
    ) -> None:
        if schedule is not None and settings:
            raise ValueError(f"Give the fit settings as schedule or by keyword, not both (got {', '.join(settings)}).")
        self.schedule = FitSchedule.checked(**settings) if schedule is None else schedule
        self.model = model
        if optimizer is None:
            check_real(learning_rate, "learning_rate", 0.0, low_open=True, hint=": e.g. 1e-3")
        self.optimizer = th.optim.Adam(model.parameters(), lr=learning_rate) if optimizer is None else optimizer
        self.action_space = action_space
        # Environment steps at the last fit: a tensor, so that an algorithm saves it among its PyTorch variables.
        self._last_update = th.zeros((), dtype=th.long)

    @property
    def last_update(self) -> int:
        """Environment steps at the last fit (:meth:`pretrain` or :meth:`train_online`)."""
        return int(self._last_update)

    @last_update.setter
    def last_update(self, num_timesteps: int) -> None:
        self._last_update.fill_(int(num_timesteps))

    @property
    def device(self) -> th.device:
        """The model's device (where replay-buffer data is put)."""
        return next(self.model.parameters()).device

    # --- fits on a data set ---------------------------------------------------------------------------------------

    def fit(
        self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor, generator: th.Generator | None = None
    ) -> dict[str, float]:
        """
        Fit the model on a data set of transitions (sets the normaliser first), for ``epochs`` epochs; marks it fitted.

        :param obs: observations ``(n, obs_dim)``, in arrival order (:func:`held_out_split` decides the split)
        :param action: actions in the environment's units ``(n, act_dim)``
        :param next_obs: next observations ``(n, obs_dim)``
        :param generator: random generator of the bootstrap and the shuffling (``None``: torch's global one)
        :return: ``{"loss": last epoch's training loss, "val_loss": held-out loss (nan when nothing is held out)}``
        """
        n = len(obs)
        if n < 2:
            raise ValueError(f"Cannot fit the dynamics model on {n} transition(s): collect more (raise learning_starts).")
        check_finite_transitions(obs, action, next_obs)
        train_idx, val_idx = held_out_split(n, self.schedule.validation_fraction, obs.device)
        self.model.set_normalizer(obs[train_idx], action[train_idx], next_obs[train_idx])
        sets = self.training_sets(train_idx, generator)
        self.model.train()
        train_loss = float("nan")
        for _ in range(self.schedule.epochs):
            shuffle = th.stack([th.randperm(sets.shape[1], generator=generator, device="cpu") for _ in range(len(sets))])
            order = th.gather(sets, 1, shuffle.to(sets.device))
            total, count = 0.0, 0
            for start in range(0, order.shape[1], self.schedule.batch_size):
                batch = order[:, start : start + self.schedule.batch_size]
                loss = self._step(self._select(obs, batch), self._select(action, batch), self._select(next_obs, batch))
                value = loss.item()
                _check_finite_loss(value, "the first fit")
                total += value * batch.shape[1]
                count += batch.shape[1]
            train_loss = total / max(count, 1)
        self.model.eval()
        self.model.fitted.fill_(True)
        return {"loss": train_loss, "val_loss": self.validation_loss(obs[val_idx], action[val_idx], next_obs[val_idx])}

    def fit_early_stopping(
        self,
        obs: th.Tensor,
        action: th.Tensor,
        next_obs: th.Tensor,
        max_steps: int,
        generator: th.Generator | None = None,
    ) -> dict[str, Any]:
        """
        Keep training on a data set of transitions (an online update; the normaliser stays as it is) with a held-out
        split and early stopping.

        Up to ``max_steps`` gradient steps on minibatches drawn with replacement from the training split (an ensemble
        member: from its own bootstrap resample of it). The validation loss is checked before the first step, every
        ``validation_interval`` steps and after the last one; training stops when it has not improved for
        ``patience`` checks (an ensemble: for any member), and the weights are set back to the best-validation
        snapshot (an ensemble: each member to its own best). Without held-out data all ``max_steps`` steps are taken
        and the last weights kept.

        :param obs: observations ``(n, obs_dim)``, in arrival order (:func:`held_out_split` decides the split)
        :param action: actions in the environment's units ``(n, act_dim)``
        :param next_obs: next observations ``(n, obs_dim)``
        :param max_steps: most gradient steps, >= 1
        :param generator: random generator of the bootstrap and the minibatches (``None``: torch's global one)
        :return: ``{"loss": mean training loss of the steps taken, "val_loss": validation loss of the kept weights,
            "n_steps": steps taken, "stopped_early": bool, "val_history": validation loss (mean over members) at each
            check, the first one before training}``
        """
        check_fit_settings(max_steps=max_steps)
        check_finite_transitions(obs, action, next_obs)
        train_idx, val_idx = held_out_split(len(obs), self.schedule.validation_fraction, obs.device)
        if len(train_idx) == 0:
            raise ValueError(f"Cannot fit the dynamics model on {len(obs)} transition(s): collect more.")
        sets = self.training_sets(train_idx, generator)
        val = (obs[val_idx], action[val_idx], next_obs[val_idx])
        has_val = len(val_idx) > 0
        params = list(self.model.parameters())
        history: list[float] = []
        best = since = th.zeros(n_members(self.model), device=obs.device)
        snapshot: list[th.Tensor] = []
        if has_val:
            best = self.validation_member_losses(*val)
            history.append(best.mean().item())
            snapshot = [p.detach().clone() for p in params]
        losses = []
        steps, stopped = 0, False
        self.model.train()
        while steps < max_steps:
            draws = th.randint(sets.shape[1], (len(sets), self.schedule.batch_size), generator=generator, device="cpu")
            batch = th.gather(sets, 1, draws.to(sets.device))
            losses.append(self._step(self._select(obs, batch), self._select(action, batch), self._select(next_obs, batch)))
            steps += 1
            if has_val and (steps % self.schedule.validation_interval == 0 or steps == max_steps):
                current = self.validation_member_losses(*val)
                history.append(current.mean().item())
                improved = current < best
                best = th.where(improved, current, best)
                since = th.where(improved, th.zeros_like(since), since + 1)
                for saved, param in zip(snapshot, params, strict=True):
                    saved.copy_(th.where(self._member_mask(improved, param), param.detach(), saved))
                if bool((since >= self.schedule.patience).all()):
                    stopped = steps < max_steps
                    break
        if has_val:
            with th.no_grad():
                for saved, param in zip(snapshot, params, strict=True):
                    param.copy_(saved)
        self.model.eval()
        mean_loss = th.stack(losses).mean().item()
        _check_finite_loss(mean_loss, "an online update")
        return {
            "loss": mean_loss,
            "val_loss": best.mean().item() if has_val else float("nan"),
            "n_steps": steps,
            "stopped_early": stopped,
            "val_history": history,
        }

    @th.no_grad()
    def validation_member_losses(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        """Loss of each member on held-out transitions, ``(n_members,)``, evaluated in chunks (``nan`` if empty)."""
        n, members = len(obs), n_members(self.model)
        if n == 0:
            return th.full((members,), float("nan"), device=obs.device)
        total = th.zeros(members, device=obs.device)
        for start in range(0, n, _VALIDATION_CHUNK):
            part = slice(start, start + _VALIDATION_CHUNK)
            total += self._member_losses(obs[part], action[part], next_obs[part]) * len(obs[part])
        return total / n

    def validation_loss(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> float:
        """Loss on held-out transitions, averaged over the members (``nan`` for an empty set)."""
        if len(obs) == 0:
            return float("nan")
        return self.validation_member_losses(obs, action, next_obs).mean().item()

    def training_sets(self, train_idx: th.Tensor, generator: th.Generator | None = None) -> th.Tensor:
        """The training transitions of each member, ``(n_members, n_train)``: all of them for a single model, a
        bootstrap resample (drawn with replacement) per member for an ensemble."""
        if not is_ensemble(self.model):
            return train_idx.unsqueeze(0)
        n = len(train_idx)
        draws = th.randint(n, (n_members(self.model), n), generator=generator, device="cpu").to(train_idx.device)
        return train_idx[draws]

    def _member_losses(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        if is_ensemble(self.model):
            return self.model.member_losses(obs, action, next_obs)
        return self.model.loss(obs, action, next_obs).reshape(1)

    def _select(self, data: th.Tensor, index: th.Tensor) -> th.Tensor:
        """Rows ``index`` ``(n_members, batch)`` of ``data``: ``(n_members, batch, dim)`` for an ensemble (each member
        its own rows), ``(batch, dim)`` for a single model."""
        return data[index] if is_ensemble(self.model) else data[index[0]]

    def _member_mask(self, mask: th.Tensor, param: th.Tensor) -> th.Tensor:
        """``mask`` ``(n_members,)`` shaped to broadcast over ``param`` (whose first dimension indexes the members of
        an ensemble)."""
        if is_ensemble(self.model):
            return mask.view(-1, *([1] * (param.dim() - 1)))
        return mask.reshape([1] * param.dim())

    def _step(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        loss = self.model.loss(obs, action, next_obs)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        return loss.detach()

    # --- fits on a replay buffer ----------------------------------------------------------------------------------

    def replay_transitions(self, replay_buffer: ReplayBuffer) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """All transitions of ``replay_buffer`` on the model's device (:func:`replay_transitions`)."""
        if self.action_space is None:
            raise ValueError("DynamicsTrainer needs the action_space to unscale replay-buffer actions.")
        return replay_transitions(replay_buffer, self.action_space, self.device)

    def pretrain(
        self,
        replay_buffer: ReplayBuffer,
        num_timesteps: int,
        seed: int | None = None,
        logger: Logger | None = None,
        verbose: int = 0,
    ) -> dict[str, float]:
        """
        The first fit of a PIP run: :meth:`fit` on everything in the replay buffer (the random-exploration data), with
        a generator seeded by ``seed`` (0 when ``None``).

        :param replay_buffer: the replay buffer
        :param num_timesteps: environment steps so far (online updates are due ``train_freq`` steps later)
        :param seed: the run's seed
        :param logger: records ``train/dynamics_loss`` and ``train/dynamics_val_loss``
        :param verbose: 1 or more: print the losses
        :return: :meth:`fit`'s losses
        """
        obs, actions, next_obs = self.replay_transitions(replay_buffer)
        generator = th.Generator(device="cpu")
        generator.manual_seed(0 if seed is None else seed)
        losses = self.fit(obs, actions, next_obs, generator=generator)
        self.last_update = num_timesteps
        if logger is not None:
            logger.record("train/dynamics_loss", losses["loss"])
            logger.record("train/dynamics_val_loss", losses["val_loss"])
        if verbose >= 1:
            print(
                f"PIP: dynamics model fitted on {len(obs)} transitions, loss {losses['loss']:.3g}, "
                f"validation loss {losses['val_loss']:.3g}"
            )
        return losses

    def update_due(self, num_timesteps: int) -> bool:
        """Whether an online update is due: ``train_freq > 0``, the model is fitted and ``train_freq`` environment
        steps have passed since the last fit."""
        train_freq = self.schedule.train_freq
        return train_freq > 0 and bool(self.model.fitted) and num_timesteps - self.last_update >= train_freq

    def train_online(
        self, replay_buffer: ReplayBuffer, num_timesteps: int, logger: Logger | None = None
    ) -> dict[str, Any] | None:
        """
        The online update of the model when one is due (:meth:`update_due`): :meth:`fit_early_stopping` on the whole
        replay buffer with up to ``gradient_steps`` steps per update due.

        :param replay_buffer: the replay buffer
        :param num_timesteps: environment steps so far
        :param logger: records ``train/dynamics_loss``, ``train/dynamics_val_loss`` and ``train/dynamics_gradient_steps``
        :return: :meth:`fit_early_stopping`'s result, ``None`` when no update was due
        """
        if not self.update_due(num_timesteps):
            return None
        n_due = (num_timesteps - self.last_update) // self.schedule.train_freq
        self.last_update += n_due * self.schedule.train_freq
        obs, actions, next_obs = self.replay_transitions(replay_buffer)
        result = self.fit_early_stopping(obs, actions, next_obs, max_steps=n_due * self.schedule.gradient_steps)
        if logger is not None:
            logger.record("train/dynamics_loss", result["loss"])
            logger.record("train/dynamics_val_loss", result["val_loss"])
            logger.record("train/dynamics_gradient_steps", result["n_steps"])
        return result
