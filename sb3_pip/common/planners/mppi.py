"""
MPPI over plans in the flavour of TD-MPC2 (Hansen, Su & Wang, 2024): an elite-weighted Gaussian refit.

The whole planner is this file: a :class:`~sb3_pip.common.planners.warm_start.WarmStartPlanner` subclass that
declares its schedules, checks its arguments and implements
:meth:`~sb3_pip.common.planners.base.BasePlanner.optimize` with the helpers of the base class.
"""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_pip.common.planners.base import Objective, PlanResult, PlanSeed
from sb3_pip.common.planners.schedules import IntSchedule, check_at_most, check_int, check_number
from sb3_pip.common.planners.warm_start import WarmStartPlanner

__all__ = ["MPPIPlanner"]


class MPPIPlanner(WarmStartPlanner):
    """
    Model-predictive path integral control over plans, with a diagonal Gaussian per batch row (TD-MPC2's flavour).

    Each iteration samples ``n_particles`` plans: the current mean and ``n_particles - 1`` draws from
    ``N(mean, std**2)``, clipped to the bounds. The ``n_elites`` best get the weights
    ``exp(temperature * (score - max_score))``, normalised to sum 1; the new mean is the weighted mean of the elites
    and the new standard deviation the square root of their weighted variance, clamped to
    ``[min_std, max_std] * (high - low) / 2``.

    Every search starts with ``std = max_std * (high - low) / 2``; its mean is the centre of the bounds, or where there
    is a warm start the final mean of the previous search shifted by one step (the memory keeps the mean, not the
    executed plan). ``n_particles`` and ``n_iterations`` accept schedules like the other planners.

    The executed plan (the result's ``best_plan``, whose first step is ``actions``) is one elite of the last iteration
    drawn with the probabilities given by the weights (a function of the generator's random numbers, so a seeded
    generator gives the same action every time). A large ``temperature`` puts all the weight on the best elite, so
    the drawn plan and the new mean are the best sample of the last population. With ``n_iterations == 0`` the best
    of ``n_particles`` uniform plans is returned (random shooting; the warm-start seed is not used).

    :param action_low: lower bounds of the actions, shape ``(A,)``
    :param action_high: upper bounds of the actions, shape ``(A,)``
    :param n_particles: population size, an int >= 1 or a schedule of ``progress_remaining`` (rounded, at least 1)
    :param n_elites: number of best samples that refit the distribution, >= 1 and <= ``n_particles``; with a schedule
        of ``n_particles`` the effective value is ``min(n_elites, current population)``
    :param n_iterations: number of refits, an int >= 0 or a schedule (rounded, at least 0)
    :param temperature: inverse temperature of the elite weights, > 0 (larger: closer to taking the best elite; it
        multiplies score differences, so it depends on the scale of the objective)
    :param min_std: floor of the standard deviation, relative to the half range ``(high - low) / 2``, >= 0
    :param max_std: ceiling and initial value of the standard deviation, relative to the half range, > 0 and
        ``>= min_std``
    :param options: by keyword, ``plan_length``, ``discount``, ``device``, ``dtype`` and ``warm_start`` (the initial
        mean is the previous final mean shifted by one step) of
        :class:`~sb3_pip.common.planners.warm_start.WarmStartPlanner`
    """

    def __init__(
        self,
        action_low: Any,
        action_high: Any,
        n_particles: IntSchedule = 64,
        n_elites: int = 8,
        n_iterations: IntSchedule = 3,
        *,
        temperature: float = 0.5,
        min_std: float = 0.05,
        max_std: float = 1.0,
        **options: Any,
    ) -> None:
        super().__init__(action_low, action_high, **options)
        self.set_schedules(n_particles=n_particles, n_iterations=n_iterations)
        self.n_elites = check_int(n_elites, "n_elites", 1, ": at least the best sample refits the distribution")
        check_at_most(self.n_elites, "n_elites", self.n_particles, "n_particles")
        self.temperature = check_number(
            temperature, "temperature", 0.0, low_open=True, hint=": use a positive value (larger: closer to the best elite)"
        )
        self.min_std = check_number(min_std, "min_std", 0.0, hint=": it is relative to the half range, e.g. 0.05")
        self.max_std = check_number(max_std, "max_std", 0.0, low_open=True, hint=": it is relative to the half range, e.g. 1")
        if self.max_std < self.min_std:
            raise ValueError(f"`max_std` ({max_std}) must be >= `min_std` ({min_std}): raise max_std or lower min_std.")

    @property
    def current_n_elites(self) -> int:
        """Effective number of elites ``min(n_elites, current_n_particles)``."""
        return min(self.n_elites, self.current_n_particles)

    def elite_weights(self, elite_values: th.Tensor) -> th.Tensor:
        """
        :param elite_values: ``(B, K)`` scores of the elites (``-inf`` allowed)
        :return: ``(B, K)`` weights ``exp(temperature * (score - max_score))`` normalised per row (uniform in a row
            whose scores are all ``-inf``)
        """
        best = elite_values.amax(dim=-1, keepdim=True)
        logits = self.temperature * (elite_values - best)
        logits = th.where(th.isfinite(best), logits, th.zeros_like(logits))
        weights = th.exp(logits)
        return weights / weights.sum(dim=-1, keepdim=True)

    def draw(self, weights: th.Tensor, generator: th.Generator | None) -> th.Tensor:
        """
        :param weights: ``(B, K)`` probabilities per row
        :param generator: the random numbers' source
        :return: ``(B,)`` an index per row drawn with these probabilities (inverse transform of one uniform number)
        """
        cumulative = weights.cumsum(dim=-1)
        u = self.uniform((weights.shape[0], 1), generator) * cumulative[:, -1:]
        return (cumulative <= u).sum(dim=-1).clamp(max=weights.shape[-1] - 1)

    @th.no_grad()
    def optimize(
        self, objective: Objective, batch_size: int, generator: th.Generator | None = None, init: PlanSeed | None = None
    ) -> PlanResult:
        """
        Run MPPI for each of ``batch_size`` start states (runs without autograd).

        :param objective: ``plans (B, P, N, A) -> per-step values (B, P, N)``, higher is better; it must not modify
            ``plans`` in place
        :param batch_size: number ``B`` of independent searches (start states / environments)
        :param generator: source of all random numbers, on the planner's device (``None``: torch's global RNG)
        :param init: initial means, and proposals in place of the last samples of the first iteration (unused
            with ``n_iterations == 0``)
        :return: an elite of the last iteration drawn by weight as ``best_plan``, the final mean as ``warm_plan``;
            ``plans`` / ``values`` are the last population and its scores
        """
        batch = self.check_batch_size(batch_size)
        particles, iterations, elites_n = self.current_n_particles, self.current_n_iterations, self.current_n_elites
        if iterations == 0:
            samples = self.uniform_plans(batch, particles, generator)
            values = self.score(objective, samples)
            return self.result_at(samples, values, values.argmax(dim=-1), values)

        low, high = self.flat_bounds()
        min_std, max_std = self.min_std * (high - low) / 2, self.max_std * (high - low) / 2
        mean = self.seeded(self.centre(batch), init)
        std = max_std.expand(batch, self.plan_dim).clone()
        for i in range(iterations):
            samples = self.gaussian_plans(mean, std, particles, generator)
            if i == 0:
                samples = self.proposed(samples, init)
            values = self.score(objective, samples)
            elites, elite_values = self.top_k(samples, values, elites_n)
            weights = self.elite_weights(elite_values)
            mean = (weights[..., None] * elites).sum(dim=1)
            variance = (weights[..., None] * (elites - mean[:, None]) ** 2).sum(dim=1)
            std = th.minimum(th.maximum(variance.sqrt(), min_std), max_std)
        rows = th.arange(batch, device=self.device)
        chosen = self.draw(weights, generator)
        return self.make_result(
            elites[rows, chosen], elite_values[rows, chosen], values.mean(dim=-1), samples, values, warm_plan=mean
        )
