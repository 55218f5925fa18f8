"""CACLAPolicy: a deterministic actor (tanh MLP) and a state-value critic V(s), each over its own RBF features."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.td3.policies import Actor
from torch import nn

from sb3_pip.common.checks import check_activation
from sb3_pip.common.features import RBFFeaturesExtractor
from sb3_pip.common.value_critic import ValueCritic, ValueCriticPolicy, make_value_critic

DEFAULT_NET_ARCH = [1024, 512, 256]  # Table I, pendulum (64-64-32 for the grid world)


def get_actor_critic_arch(net_arch: list[int] | dict[str, list[int]] | None) -> tuple[list[int], list[int]]:
    """
    Hidden layers of the actor and of the critic from ``net_arch``.

    :param net_arch: one list for both networks, ``dict(pi=[...], vf=[...])`` (a missing key takes the default), or
        ``None`` (the default, 1024-512-256, for both)
    :return: ``(actor_arch, critic_arch)``
    """

    def check(layers: Any, name: str) -> list[int]:
        if not isinstance(layers, (list, tuple)) or not all(isinstance(n, int) and n >= 1 for n in layers):
            raise ValueError(f"`net_arch` {name} must be a list of positive layer sizes, got {layers!r}.")
        return list(layers)

    if net_arch is None:
        return list(DEFAULT_NET_ARCH), list(DEFAULT_NET_ARCH)
    if isinstance(net_arch, dict):
        unknown = set(net_arch) - {"pi", "vf"}
        if unknown:
            raise ValueError(
                f"`net_arch` keys must be 'pi' (actor) and 'vf' (critic), got {sorted(unknown)}: "
                "e.g. net_arch=dict(pi=[64, 64, 32], vf=[64, 64, 32])."
            )
        return (
            check(net_arch.get("pi", DEFAULT_NET_ARCH), "'pi'"),
            check(net_arch.get("vf", DEFAULT_NET_ARCH), "'vf'"),
        )
    layers = check(net_arch, "(for both networks)")
    return layers, list(layers)


class CACLAPolicy(ValueCriticPolicy):
    """
    Policy of CACLA: a deterministic actor ``pi(s)`` (features, tanh hidden layers, tanh output in ``[-1, 1]``,
    unscaled to the action bounds by ``predict`` as for TD3's actor) and a state-value critic ``V(s)`` with a target
    copy. Actor and critic each own a features extractor (the RBF grid on the paper's tasks), as in the paper.

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D ``Box`` action space
    :param lr_schedule: critic learning-rate schedule
    :param net_arch: hidden layers, one list for both networks or ``dict(pi=[...], vf=[...])``
        (Table I: 1024-512-256 for the pendulum, the default, and 64-64-32 for the grid world)
    :param activation_fn: activation of the critic's hidden layers (relu in the paper)
    :param actor_activation_fn: activation of the actor's hidden layers (tanh in the paper)
    :param features_extractor_class: features of actor and critic (:class:`~sb3_pip.CACLA` passes the environment's RBF
        grid or standardised observations; built alone, the RBF grid)
    :param features_extractor_kwargs: their keyword arguments (e.g. ``n_centers=(5, 5, 17)``)
    :param normalize_images: as in SB3
    :param optimizer_class: optimizer of actor and critic
    :param optimizer_kwargs: its keyword arguments
    :param actor_lr_schedule: actor learning-rate schedule (``None``: ``lr_schedule``)
    """

    actor: Actor
    space_reasons = ("CACLA", "its actor outputs continuous actions", "")

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        actor_activation_fn: type[nn.Module] = nn.Tanh,
        features_extractor_class: type[BaseFeaturesExtractor] = RBFFeaturesExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        actor_lr_schedule: Schedule | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
            squash_output=True,
        )
        self.actor_net_arch, self.critic_net_arch = get_actor_critic_arch(net_arch)
        self.actor_activation_fn = check_activation(actor_activation_fn, "actor_activation_fn")
        self._build(lr_schedule, lr_schedule if actor_lr_schedule is None else actor_lr_schedule)

    def _build(self, lr_schedule: Schedule, actor_lr_schedule: Schedule) -> None:
        self.actor = self.make_actor()
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=actor_lr_schedule(1), **self.optimizer_kwargs)
        self._build_critic()
        self.critic.optimizer = self.optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def make_actor(self) -> Actor:
        """A new actor with its own features extractor (SB3's TD3 actor: MLP with a tanh output)."""
        features_extractor = self.make_features_extractor()
        return Actor(
            self.observation_space,
            self.action_space,  # type: ignore[arg-type]
            net_arch=self.actor_net_arch,
            features_extractor=features_extractor,
            features_dim=features_extractor.features_dim,
            activation_fn=self.actor_activation_fn,
            normalize_images=self.normalize_images,
        )

    def make_critic(self) -> ValueCritic:
        """A new state-value critic with its own features extractor."""
        return make_value_critic(self, self.critic_net_arch, self.activation_fn)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        # The actor is deterministic: exploration noise is added by the algorithm (action_noise).
        assert isinstance(observation, th.Tensor)
        self.check_finite_observations(observation, "the actor acts on the observation")
        return self.actor(observation)

    def set_training_mode(self, mode: bool) -> None:
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.training = mode


MlpPolicy = CACLAPolicy
