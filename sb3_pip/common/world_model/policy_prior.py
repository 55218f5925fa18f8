"""The world model's policy prior: an actor ``pi(s)`` that learns to make the plans the planner scores best, so that its
plan seeds every search (TD-MPC2's planner samples part of its population from its policy in the same way).

With 6-D actions a plan of 5 steps is a 30-D search, which a swarm of 50 particles over 3 iterations covers thinly;
the prior's plan, unrolled through the dynamics model closed-loop (``a_n = pi(s_n)``, ``s_{n+1} = f(s_n, a_n)``),
starts the search where earlier searches ended up, and the planner keeps it only where it scores better than what
the search finds."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn

from sb3_pip.common.box_scaling import box_scaling
from sb3_pip.common.checks import check_int_arg, check_layers, check_real
from sb3_pip.common.world_model.base import FitContext, WorldModelPart

__all__ = ["PolicyPriorPart", "PriorActor", "unroll_actor"]

#: a dynamics model's step ``(obs (M, obs_dim), action (M, act_dim)) -> next_obs (M, obs_dim)``
Step = Callable[[th.Tensor, th.Tensor], th.Tensor]


class PriorActor(nn.Module):
    """
    A deterministic actor ``pi(s)`` in the action space's units: an MLP on the observation (scaled to ``[-1, 1]`` by
    the bounds of the observation box where it has bounds), each hidden layer followed by a layer norm (so that
    unbounded observations of any scale train alike) and a ReLU, and a ``tanh`` onto the action box.

    :param observation_space: 1-D ``Box`` observation space
    :param action_space: 1-D bounded ``Box`` action space
    :param net_arch: hidden layer sizes
    """

    def __init__(
        self, observation_space: spaces.Box, action_space: spaces.Box, net_arch: list[int] | tuple[int, ...] = (256, 256)
    ) -> None:
        super().__init__()
        self.net_arch = check_layers(net_arch, "policy_prior_kwargs net_arch", allow_empty=False)
        for name, space in (("obs", observation_space), ("act", action_space)):
            center, half = box_scaling(space)
            self.register_buffer(f"{name}_center", center, persistent=False)  # rebuilt from the space, so not saved
            self.register_buffer(f"{name}_half", half, persistent=False)
        layers: list[nn.Module] = []
        size = int(np.prod(observation_space.shape))  # type: ignore[arg-type]
        for hidden in self.net_arch:
            layers += [nn.Linear(size, hidden), nn.LayerNorm(hidden), nn.ReLU()]
            size = hidden
        layers.append(nn.Linear(size, int(np.prod(action_space.shape))))  # type: ignore[arg-type]
        self.net = nn.Sequential(*layers)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        """Actions ``(*batch, act_dim)`` for observations ``(*batch, obs_dim)``, inside the action box."""
        out = self.net((obs.float() - self.obs_center) / self.obs_half)
        return self.act_center + self.act_half * th.tanh(out)


def unroll_actor(actor: nn.Module, step: Step, obs: th.Tensor, plan_length: int) -> tuple[th.Tensor, th.Tensor]:
    """
    The plan an actor makes from ``obs`` ``(B, obs_dim)`` through a dynamics model's ``step``, closed-loop: ``a_n =
    actor(s_n)``, ``s_{n+1} = step(s_n, a_n)``. Differentiable in the actor's weights (where ``step`` is).

    :return: the plans ``(B, 1, N, A)`` and the states they lead to ``(B, 1, N, obs_dim)``
    """
    state, actions, states = obs, [], []
    for _ in range(plan_length):
        action = actor(state)
        state = step(state, action)
        actions.append(action)
        states.append(state)
    return th.stack(actions, dim=1).unsqueeze(1), th.stack(states, dim=1).unsqueeze(1)


class PolicyPriorPart(WorldModelPart):
    """
    The policy prior as a part of the world model. :meth:`fit_batches` takes one Adam step per critic minibatch on
    ``-score``, the planner's own score of the plan the actor makes from each observation of the minibatch (given by
    the algorithm as the context's ``policy_scores``: the actor unrolled closed-loop through the dynamics model,
    scored with the critic, and the reward and termination models where there are), its gradient taken through the
    dynamics model and the critic into the actor's weights only (``train/policy_prior_score``). Once it has learned
    (:attr:`is_active`), the algorithm's planner tries its plan in every search (``proposals``).

    It needs a differentiable dynamics model (the learned ones are; the environment's perfect model is not).

    :param observation_space: the observation space the policy sees
    :param action_space: the action space
    :param learning_rate: Adam learning rate, > 0
    :param net_arch: hidden layer sizes of :class:`PriorActor`
    :param n_proposals: plans the prior proposes to each search, >= 1: its own plan, and ``n_proposals - 1`` draws
        around it (Gaussian, clipped to the bounds)
    :param proposal_noise: the standard deviation of those draws, as a fraction of the action range's half-width, >= 0
    """

    name = "policy_prior"

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        learning_rate: float = 3e-4,
        net_arch: list[int] | tuple[int, ...] = (256, 256),
        n_proposals: int = 1,
        proposal_noise: float = 0.2,
    ) -> None:
        super().__init__(observation_space, action_space)
        self.learning_rate = check_real(learning_rate, "policy_prior_kwargs learning_rate", 0.0, low_open=True)
        self.n_proposals = check_int_arg(n_proposals, "policy_prior_kwargs n_proposals", 1)
        self.proposal_noise = check_real(proposal_noise, "policy_prior_kwargs proposal_noise", 0.0)
        with th.random.fork_rng(devices=[]):  # drawn from the global stream, which is then as it was
            self.actor = PriorActor(observation_space, action_space, net_arch)
        #: Adam steps taken so far (0: the prior proposes nothing yet)
        self.register_buffer("updates", th.zeros((), dtype=th.long))
        self.optimizer = th.optim.Adam(self.actor.parameters(), lr=self.learning_rate)

    @property
    def is_active(self) -> bool:
        """Whether the prior has learned at all (before, it proposes nothing)."""
        return bool(self.updates > 0)

    @th.no_grad()
    def propose(self, obs: th.Tensor, step: Step, plan_length: int) -> th.Tensor:
        """The prior's plan from each observation ``(B, obs_dim)`` through ``step``: ``(B, 1, N, A)``."""
        return unroll_actor(self.actor, step, obs, plan_length)[0]

    def fit_batches(self, batches: list[ReplayBufferSamples], context: FitContext) -> None:
        if not batches:
            return
        if context.policy_scores is None:
            raise ValueError(
                "The policy prior learns to maximise the planner's score of its plans, and this algorithm passes none "
                "(FitContext.policy_scores): use it with PIP (policy_prior=True)."
            )
        parameters = list(self.actor.parameters())
        scores = []
        for replay_data in batches:
            score = context.policy_scores(replay_data.observations.float(), self.actor).mean()
            value = score.item()
            if not np.isfinite(value):
                raise ValueError(
                    f"The policy prior's score is {value}: the critic or the world model returns non-finite values "
                    "along the prior's plans, so a step on it would make its weights non-finite."
                )
            grads = th.autograd.grad(-score, parameters, allow_unused=True)
            if all(grad is None for grad in grads):
                raise ValueError(
                    "The policy prior learns through the dynamics model's gradient, and the plans' scores do not depend "
                    "on its actions: use a differentiable dynamics model (dynamics_model='learned' or 'ensemble'), "
                    "or set policy_prior=False."
                )
            self.optimizer.zero_grad(set_to_none=True)
            for parameter, grad in zip(parameters, grads, strict=True):
                parameter.grad = grad
            self.optimizer.step()
            self.updates += 1
            scores.append(value)
        context.record("train/policy_prior_score", float(np.mean(scores)))

    def optimizers(self) -> dict[str, th.optim.Optimizer]:
        return {"optimizer": self.optimizer}

    def extra_repr(self) -> str:
        return f"learning_rate={self.learning_rate}, n_proposals={self.n_proposals}, proposal_noise={self.proposal_noise}"
