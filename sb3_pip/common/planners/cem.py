"""The cross-entropy method over plans, a common alternative to the paper's PSO."""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import torch as th

from sb3_pip.common.planners.base import Objective, PlanResult, PlanSeed
from sb3_pip.common.planners.schedules import IntSchedule, check_at_most, check_int, check_number
from sb3_pip.common.planners.warm_start import WarmStartPlanner

__all__ = ["CEMPlanner"]

_N_SAMPLES_DEPRECATION = (
    "CEMPlanner's `n_samples` is deprecated and will be removed in the next release: use `n_particles` (the same "
    "population size)."
)


class CEMPlanner(WarmStartPlanner):
    """
    Cross-entropy method over plans, with a diagonal Gaussian per batch row.

    Each iteration samples ``n_particles`` plans: the current mean and ``n_particles - 1`` draws from
    ``N(mean, std**2)``, clipped to the bounds. The ``n_elites`` best refit the distribution with smoothing:
    ``mean <- momentum * mean + (1 - momentum) * elite_mean`` and likewise for ``std`` (the elites' population
    standard deviation), then ``std`` is floored at ``min_std * (high - low) / 2``. The result is the best sample seen
    over all iterations. The initial mean is the centre of the bounds, or the warm-start plan (previous best shifted
    by one step) where there is one. With ``n_iterations == 0`` the best of ``n_particles`` uniform plans is returned
    (the warm-start seed is not used; with one sample, a uniformly random plan).

    ``n_samples`` (the former name of ``n_particles``, as argument and attribute, with ``current_n_samples``) still
    works, with a ``DeprecationWarning``.

    :param action_low: lower bounds of the actions, shape ``(A,)``
    :param action_high: upper bounds of the actions, shape ``(A,)``
    :param n_particles: population size, an int >= 1 or a schedule of ``progress_remaining`` (rounded, at least 1);
        default 64
    :param n_elites: number of best samples that refit the distribution; with a schedule of ``n_particles`` the
        effective value is ``min(n_elites, current population)``
    :param n_iterations: number of CEM iterations, an int >= 0 or a schedule (rounded, at least 0)
    :param init_std: initial standard deviation in action units, a number or one per action dimension
        (default ``(high - low) / 2``)
    :param min_std: floor of the standard deviation, relative to the half range ``(high - low) / 2``
    :param momentum: weight of the previous mean / std in the refit, in ``[0, 1)``
    :param n_samples: deprecated name of ``n_particles``
    :param options: by keyword, ``plan_length``, ``discount``, ``device``, ``dtype`` and ``warm_start`` (the
        initial mean is the previous best plan shifted by one step) of
        :class:`~sb3_pip.common.planners.warm_start.WarmStartPlanner`
    """

    def __init__(
        self,
        action_low: Any,
        action_high: Any,
        n_particles: IntSchedule | None = None,
        n_elites: int = 8,
        n_iterations: IntSchedule = 3,
        *,
        init_std: float | np.ndarray | list[float] | None = None,
        min_std: float = 0.05,
        momentum: float = 0.1,
        n_samples: IntSchedule | None = None,
        **options: Any,
    ) -> None:
        if n_samples is not None:
            if n_particles is not None:
                raise ValueError("Pass only `n_particles` to CEMPlanner (`n_samples` is its deprecated name).")
            warnings.warn(_N_SAMPLES_DEPRECATION, DeprecationWarning, stacklevel=2)
            n_particles = n_samples
        super().__init__(action_low, action_high, **options)
        self.set_schedules(n_particles=64 if n_particles is None else n_particles, n_iterations=n_iterations)
        self.n_elites = check_int(n_elites, "n_elites", 1)
        check_at_most(self.n_elites, "n_elites", self.n_particles, "n_particles")
        half_range = (self.action_high - self.action_low) / 2
        if init_std is None:
            std = half_range.clone()
        else:
            try:
                std_np = np.broadcast_to(np.asarray(init_std, dtype=np.float64), (self.action_dim,))
            except (TypeError, ValueError) as error:
                raise ValueError(
                    f"`init_std` must be a number or one per action dimension ({self.action_dim}), got {init_std!r}."
                ) from error
            if not np.all(np.isfinite(std_np)) or np.any(std_np <= 0):
                raise ValueError(f"`init_std` must be finite and > 0, got {init_std!r}.")
            std = th.as_tensor(std_np.copy(), dtype=self.dtype, device=self.device)
        self.init_std = std
        self.min_std = check_number(min_std, "min_std", 0.0)
        self.momentum = check_number(momentum, "momentum", 0.0, 1.0, high_open=True)

    # ------------------------------------------------------------------ the deprecated name of n_particles

    @property
    def n_samples(self) -> IntSchedule:
        """Deprecated name of :attr:`n_particles`."""
        warnings.warn(_N_SAMPLES_DEPRECATION, DeprecationWarning, stacklevel=2)
        return self.n_particles

    @n_samples.setter
    def n_samples(self, value: IntSchedule) -> None:
        warnings.warn(_N_SAMPLES_DEPRECATION, DeprecationWarning, stacklevel=2)
        self.n_particles = value

    @property
    def current_n_samples(self) -> int:
        """Deprecated name of ``current_n_particles``."""
        warnings.warn(_N_SAMPLES_DEPRECATION, DeprecationWarning, stacklevel=2)
        return self.current_n_particles

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickle, planners pickled with the former attribute names included."""
        for old, new in (("n_samples", "n_particles"), ("current_n_samples", "current_n_particles")):
            if old in state:
                state.setdefault(new, state.pop(old))
        self.__dict__.update(state)

    # ------------------------------------------------------------------ the optimiser

    @property
    def current_n_elites(self) -> int:
        """Effective number of elites ``min(n_elites, current_n_particles)``."""
        return min(self.n_elites, self.current_n_particles)

    @th.no_grad()
    def optimize(
        self, objective: Objective, batch_size: int, generator: th.Generator | None = None, init: PlanSeed | None = None
    ) -> PlanResult:
        """
        Run the cross-entropy method for each of ``batch_size`` start states (runs without autograd).

        :param objective: ``plans (B, P, N, A) -> per-step values (B, P, N)``, higher is better; it must not modify
            ``plans`` in place
        :param batch_size: number ``B`` of independent searches (start states / environments)
        :param generator: source of all random numbers, on the planner's device (``None``: torch's global RNG)
        :param init: initial means, and proposals in place of the last samples of the first iteration (unused
            with ``n_iterations == 0``)
        :return: the best sample seen; ``plans`` / ``values`` are the last population and its scores
        """
        batch = self.check_batch_size(batch_size)
        samples_n, iterations, dim = self.current_n_particles, self.current_n_iterations, self.plan_dim
        elites_n = self.current_n_elites

        if iterations == 0:
            samples = self.uniform_plans(batch, samples_n, generator)
            values = self.score(objective, samples)
            return self.result_at(samples, values, values.argmax(dim=-1), values)

        low, high = self.flat_bounds()
        mean = self.seeded(self.centre(batch), init)
        std = self.init_std.repeat(self.plan_length).expand(batch, dim).clone()
        min_std = self.min_std * (high - low) / 2
        best_pos = mean.clone()
        best_val = th.full((batch,), -math.inf, device=self.device, dtype=self.dtype)
        for i in range(iterations):
            samples = self.gaussian_plans(mean, std, samples_n, generator)
            if i == 0:
                samples = self.proposed(samples, init)
            values = self.score(objective, samples)
            best_pos, best_val = self.keep_best(best_pos, best_val, samples, values)
            elites, _ = self.top_k(samples, values, elites_n)
            mean = self.momentum * mean + (1 - self.momentum) * elites.mean(dim=1)
            std = self.momentum * std + (1 - self.momentum) * elites.std(dim=1, unbiased=False)
            std = th.maximum(std, min_std)
        return self.make_result(best_pos, best_val, values.mean(dim=-1), samples, values)
