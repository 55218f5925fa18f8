"""The state-value critic V(s), its TD(0) loss and the policy base that holds it, shared by PIP and CACLA."""

from __future__ import annotations

import inspect
import math
import os
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, create_mlp
from stable_baselines3.common.type_aliases import PyTorchObs, ReplayBufferSamples
from torch import nn
from torch.nn import functional as F

from sb3_pip.common.checks import check_action_bounds, check_activation, check_kwargs, non_finite_rows
from sb3_pip.common.coordinates import ObservationUnnormalizer
from sb3_pip.common.flatten import flatten_dict_observation
from sb3_pip.common.images import image_observation_error, is_image_space
from sb3_pip.utils.files import write_atomically


class ValueCritic(BaseModel):
    """
    State-value network ``V(s)``: a features extractor (RBF features by default in the policies) followed by an MLP
    with one output.

    :param observation_space: observation space
    :param action_space: action space (unused by the network, kept for SB3's ``BaseModel``)
    :param net_arch: hidden layer sizes
    :param features_extractor: the features extractor (owned by this critic)
    :param features_dim: its output size
    :param activation_fn: activation of the hidden layers
    :param normalize_images: as in SB3 (no effect for vector observations)
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        normalize_images: bool = True,
    ) -> None:
        super().__init__(
            observation_space, action_space, features_extractor=features_extractor, normalize_images=normalize_images
        )
        self.net_arch = net_arch
        self.features_dim = features_dim
        self.activation_fn = activation_fn
        self.v_net = nn.Sequential(*create_mlp(features_dim, 1, net_arch, activation_fn))
        #: rows evaluated at once by :meth:`values` (larger batches are split)
        self.chunk_rows = 4096

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """``V(obs)`` with shape ``(batch, 1)``."""
        return self.v_net(self.extract_features(obs, self.features_extractor))

    def values(self, obs: th.Tensor) -> th.Tensor:
        """``V`` for observations of any leading shape ``(*batch, obs_dim)``, returned as ``(*batch,)``.

        Skips SB3's preprocessing (observations are already float vectors here): this is the planner's hot path.
        """
        flat = obs.reshape(-1, obs.shape[-1])
        if flat.shape[0] <= self.chunk_rows:
            return self.v_net(self.features_extractor(flat)).reshape(obs.shape[:-1])
        # Large batches in chunks, so the (rows x features) activations stay in the CPU's cache
        chunks = [self.v_net(self.features_extractor(chunk)) for chunk in flat.split(self.chunk_rows)]
        return th.cat(chunks).reshape(obs.shape[:-1])


def make_value_critic(policy: BasePolicy, net_arch: list[int], activation_fn: type[nn.Module]) -> ValueCritic:
    """A new :class:`ValueCritic` for ``policy``'s spaces, with a features extractor of its own (the policy's class and
    keyword arguments)."""
    features_extractor = policy.make_features_extractor()
    return ValueCritic(
        policy.observation_space,
        policy.action_space,
        net_arch=net_arch,
        features_extractor=features_extractor,
        features_dim=features_extractor.features_dim,
        activation_fn=activation_fn,
        normalize_images=policy.normalize_images,
    )


def td0_targets(replay_data: ReplayBufferSamples, next_values: th.Tensor, gamma: float) -> th.Tensor:
    """TD(0) targets ``r + gamma (1 - done) V(s')``.

    ``dones`` from SB3's replay buffer are already zero on time-limit truncations (``handle_timeout_termination``),
    so bootstrapping is cut only on true termination. n-step buffers provide their own ``discounts``.
    """
    discounts = replay_data.discounts if getattr(replay_data, "discounts", None) is not None else gamma
    return replay_data.rewards + (1.0 - replay_data.dones) * discounts * next_values


def td0_critic_loss(
    critic: ValueCritic, target_critic: ValueCritic, replay_data: ReplayBufferSamples, gamma: float
) -> tuple[th.Tensor, th.Tensor]:
    """The critic's loss ``(r + gamma V_target(s') - V(s))^2`` (mean over the batch) and the TD errors (detached).

    :param critic: the critic being trained
    :param target_critic: the critic used for bootstrapping (may be ``critic`` itself: no target network)
    :param replay_data: a batch from the replay buffer
    :param gamma: discount factor
    :return: ``(loss, td_errors)`` with ``td_errors`` of shape ``(batch, 1)``
    """
    with th.no_grad():
        targets = td0_targets(replay_data, target_critic(replay_data.next_observations), gamma)
    values = critic(replay_data.observations)
    loss = F.mse_loss(values, targets)
    return loss, (targets - values).detach()


def td0_critic_step(
    critic: ValueCritic,
    target_critic: ValueCritic,
    optimizer: th.optim.Optimizer,
    replay_data: ReplayBufferSamples,
    gamma: float,
) -> tuple[float, th.Tensor]:
    """One gradient step of :func:`td0_critic_loss`: the loss (a float) and the TD errors from before the step."""
    loss, td_errors = td0_critic_loss(critic, target_critic, replay_data, gamma)
    return optimizer_step(optimizer, loss, "critic's TD(0) loss"), td_errors


def optimizer_step(optimizer: th.optim.Optimizer, loss: th.Tensor, name: str = "loss") -> float:
    """
    One gradient step of ``optimizer`` on ``loss``; returns the loss as a float.

    :param optimizer: the optimizer of the network
    :param loss: the scalar to minimise
    :param name: what the loss is, for the error message (``"critic's TD(0) loss"``)
    :raises ValueError: if the loss is NaN or infinite (checked before the step, so the weights stay as they were)
    """
    value = loss.item()
    if not math.isfinite(value):
        raise ValueError(
            f"The {name} is {value}: a step on it would make the weights non-finite. The values sampled from the "
            "replay buffer or the weights themselves are out of range (a reward or observation of huge magnitude, or a "
            "learning rate too high for them): scale the rewards and observations, or lower the learning rate."
        )
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return value


#: the kinds of parameter that a constructor call can pass by name
_NAMED = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)


class ValueCriticPolicy(BasePolicy):
    """
    Base of the PIP and CACLA policies: 1-D ``Box`` spaces (:meth:`check_spaces`), and a state-value
    critic ``V(s)`` with a target copy, each with a features extractor of its own (:meth:`_build_critic`, with the
    subclass's :meth:`make_critic`).

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param net_arch: hidden layers (as the subclass reads them)
    :param activation_fn: activation of the critic's hidden layers
    :param features_extractor_class: features of the networks
    :param features_extractor_kwargs: their keyword arguments
    :param normalize_images: as in SB3
    :param optimizer_class: optimizer of the networks
    :param optimizer_kwargs: its keyword arguments
    :param squash_output: whether the actions are squashed to ``[-1, 1]`` (SB3's ``BasePolicy``)
    """

    critic: ValueCritic
    critic_target: ValueCritic
    #: the algorithm named in the space errors, why it needs a ``Box`` action space, what flattening is for
    space_reasons: ClassVar[tuple[str, str, str]] = ("The policy", "it outputs continuous actions", "")

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        net_arch: Any,
        activation_fn: type[nn.Module],
        features_extractor_class: type[BaseFeaturesExtractor],
        features_extractor_kwargs: dict[str, Any] | None,
        normalize_images: bool,
        optimizer_class: type[th.optim.Optimizer],
        optimizer_kwargs: dict[str, Any] | None,
        squash_output: bool,
    ) -> None:
        self.check_spaces(observation_space, action_space)
        check_activation(activation_fn, "activation_fn")
        if not (isinstance(features_extractor_class, type) and issubclass(features_extractor_class, BaseFeaturesExtractor)):
            raise ValueError(
                f"features_extractor_class must be a BaseFeaturesExtractor subclass, got {features_extractor_class!r}."
            )
        if not (isinstance(optimizer_class, type) and issubclass(optimizer_class, th.optim.Optimizer)):
            raise ValueError(
                f"optimizer_class must be a torch.optim.Optimizer subclass (e.g. torch.optim.Adam), got {optimizer_class!r}."
            )
        check_kwargs(features_extractor_kwargs, "features_extractor_kwargs")
        check_kwargs(optimizer_kwargs, "optimizer_kwargs")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
            squash_output=squash_output,
        )
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        #: the ``Dict`` observation space the algorithm flattens observations from (``None``: a ``Box`` env)
        self.dict_observation_space: spaces.Dict | None = None
        #: maps observations normalised by a ``VecNormalize`` back to the environment's own (the identity without one;
        #: synced by the algorithm), so that the critic, the world model and the planner work in those
        self.obs_unnormalizer = ObservationUnnormalizer(int(observation_space.shape[0]))

    @classmethod
    def check_spaces(cls, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        """A ``ValueError`` unless both spaces are 1-D ``Box`` spaces, saying why and what to do (``space_reasons``;
        for an image, :func:`~sb3_pip.common.images.image_observation_error`), and unless the action space has finite
        bounds with ``low < high`` in every dimension (:func:`~sb3_pip.common.checks.check_action_bounds`)."""
        name, action_reason, observation_reason = cls.space_reasons
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise ValueError(f"{name} needs a 1-D Box action space, got {action_space}: {action_reason}.")
        if is_image_space(observation_space):  # advice to flatten pixels would mislead: say what works instead
            raise image_observation_error(name, observation_space)
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                f"{name} needs a 1-D Box observation space, got {observation_space}: flatten it "
                f"(gymnasium.wrappers.FlattenObservation){observation_reason}."
            )
        for kind, space in (("action", action_space), ("observation", observation_space)):
            if space.shape[0] == 0:
                raise ValueError(f"{name} needs at least one {kind} dimension, got {space}: the {kind} space is empty.")
        check_action_bounds(action_space, name)  # finite, low < high: actions are scaled by the width

    def obs_to_tensor(self, observation: np.ndarray | dict[str, np.ndarray]) -> tuple[PyTorchObs, bool]:
        """SB3's ``obs_to_tensor``, in the environment's own coordinates: a ``Dict`` observation (one, or a VecEnv's
        batch) of the space the algorithm flattened in training (``dict_observation_space``, set by it) is flattened
        the same way first (:func:`~sb3_pip.common.flatten.flatten_dict_observation`), and an observation normalised
        by a ``VecNormalize`` is mapped back through its statistics (:attr:`obs_unnormalizer`)."""
        if isinstance(observation, dict) and self.dict_observation_space is not None:
            observation = flatten_dict_observation(self.dict_observation_space, observation)
        obs, vectorized = super().obs_to_tensor(observation)
        return self.obs_unnormalizer(obs), vectorized  # type: ignore[arg-type]

    def check_finite_observations(self, obs: th.Tensor, why: str) -> None:
        """A ``ValueError`` naming the rows of a batch of observations ``(n, obs_dim)`` that hold a NaN or infinite
        value (``why``: why an action needs a finite observation)."""
        rows = non_finite_rows(obs)[:8]
        if rows:
            raise ValueError(
                f"{self.space_reasons[0]} got non-finite observations (NaN or inf) in row(s) {rows}: {why}, so it "
                "must be finite."
            )

    def make_critic(self) -> ValueCritic:
        """A new state-value critic with its own features extractor."""
        raise NotImplementedError

    def _build_critic(self) -> None:
        """The critic and its target copy (same weights, never in training mode)."""
        self.critic = self.make_critic()
        self.critic_target = self.make_critic()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.set_training_mode(False)

    def save(self, path: str | os.PathLike) -> None:  # type: ignore[override]
        """SB3's ``BasePolicy.save``, written whole or not at all: through a temporary file renamed over ``path``
        (:func:`~sb3_pip.utils.files.write_atomically`), so a kill during the save leaves the previous file.

        :raises OSError: where the file cannot be written (a full disk: ``ENOSPC``), naming it
        """
        base_save = super().save  # torch.save, given the open file: a failed write is the OS's OSError
        write_atomically(path, base_save, what="the policy", mode="wb")

    #: constructor arguments a policy file does not keep: SB3's ``BasePolicy`` saves the spaces and
    #: ``normalize_images`` itself, and ``squash_output`` is set by the subclass, not passed to it
    unsaved_arguments: ClassVar[tuple[str, ...]] = ("observation_space", "action_space", "normalize_images", "squash_output")
    #: constructor arguments kept in an attribute of another name (``{argument: attribute}``)
    argument_attributes: ClassVar[dict[str, str]] = {}

    @classmethod
    def _constructor_argument_names(cls) -> list[str]:
        """The named arguments of ``__init__``, and those of the parent's where it passes ``**kwargs`` on."""
        names: list[str] = []
        for klass in cls.__mro__:
            if "__init__" not in vars(klass):
                continue
            parameters = inspect.signature(klass.__init__).parameters.values()
            names += [p.name for p in parameters if p.kind in _NAMED and p.name != "self" and p.name not in names]
            if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
                break
        return names

    def _get_constructor_parameters(self) -> dict[str, Any]:
        """Every argument of the class's ``__init__`` but :attr:`unsaved_arguments`, from the attribute of its name
        (or :attr:`argument_attributes`); learning-rate schedules (``*lr_schedule``) as SB3's dummy, since the policy
        alone loads without them. A subclass that adds an argument is saved with it, with nothing else to list."""
        data = super()._get_constructor_parameters()
        for name in self._constructor_argument_names():
            if name in self.unsaved_arguments:
                continue
            if name.endswith("lr_schedule"):
                data[name] = self._dummy_schedule
                continue
            attribute = self.argument_attributes.get(name, name)
            if not hasattr(self, attribute):
                raise AttributeError(
                    f"{type(self).__name__} takes `{name}` but keeps no attribute `{attribute}` to save it from: store "
                    "it under that name, map it in `argument_attributes`, or list it in `unsaved_arguments`."
                )
            data[name] = getattr(self, attribute)
        return data
