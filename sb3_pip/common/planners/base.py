"""
The optimiser interface every planner implements, and the helpers a new planner builds on.

A planner searches open-loop action sequences ("plans") of ``plan_length`` steps that maximise a score computed by a
user-supplied :data:`Objective`. Every operation is batched over ``(B, P, N, A)`` tensors (``B`` start states,
``P`` candidate plans, ``N`` steps, ``A`` action dimensions): there is no Python loop over start states or
candidates, only over the optimiser's iterations (and, with one generator per row, over the rows as each draws its
random numbers: :data:`Generators`). Inside an optimiser plans are flattened step-major to
``(B, P, D)`` with ``D = N * A``.

A new planner subclasses :class:`~sb3_pip.common.planners.warm_start.WarmStartPlanner` (or :class:`BasePlanner` for
one without memory), declares its scheduled hyper-parameters in :attr:`BasePlanner.schedules` and implements
:meth:`BasePlanner.optimize` with the helpers below (:meth:`~BasePlanner.uniform_plans`,
:meth:`~BasePlanner.gaussian_plans`, :meth:`~BasePlanner.score`, :meth:`~BasePlanner.top_k`,
:meth:`~BasePlanner.make_result` ...); :mod:`sb3_pip.common.planners.mppi` is an example.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np
import torch as th

from sb3_pip.common.checks import check_device
from sb3_pip.common.planners.schedules import (
    IntSchedule,
    check_int,
    check_int_or_schedule,
    check_number,
    evaluate_int_schedule,
)

__all__ = ["BasePlanner", "Generators", "Objective", "PlanResult", "PlanSeed", "as_bound", "resolve_device"]

#: the source of a search's random numbers: torch's global RNG (``None``), one generator, or a sequence of generators
#: with one per batch row, each of which draws that row's numbers: a row's search then depends on its own generator
#: only, not on the other rows or the batch size (deterministic planning per observation)
Generators = th.Generator | Sequence[th.Generator] | None

#: ``objective(plans)`` with ``plans`` of shape ``(B, P, N, A)`` returns per-step values of shape ``(B, P, N)``
#: (higher is better); a planner scores a plan with ``sum_n discount**n * values[..., n]``.
Objective = Callable[[th.Tensor], th.Tensor]


@dataclass
class PlanResult:
    """
    What a planner's ``plan`` and ``optimize`` return (all tensors on the planner's device, in its dtype).

    :param actions: ``(B, A)`` first action of ``best_plan``, to execute now
    :param best_plan: ``(B, N, A)`` the plan whose first action is executed (PSO, CEM: the best plan found; MPPI: an
        elite of the last iteration drawn by weight)
    :param best_value: ``(B,)`` score of ``best_plan``
    :param mean_value: ``(B,)`` mean score of the plans evaluated in the last objective call
    :param plans: ``(B, P, N, A)`` final candidate set (PSO: the personal bests; CEM, MPPI: the last population)
    :param values: ``(B, P)`` scores of ``plans``
    :param warm_plan: ``(B, N, A)`` the plan a warm-started planner keeps to seed its next search (PSO, CEM:
        ``best_plan``; MPPI: the final mean); ``None`` means ``best_plan``
    """

    actions: th.Tensor
    best_plan: th.Tensor
    best_value: th.Tensor
    mean_value: th.Tensor
    plans: th.Tensor
    values: th.Tensor
    warm_plan: th.Tensor | None = None


class PlanSeed(NamedTuple):
    """
    A seed of a search, one plan per batch row (a warm start): :meth:`BasePlanner.optimize` starts from ``plan`` in
    the rows where ``valid`` is true. ``proposals`` are further plans of every row (a policy's), which take the
    place of the last candidates of the first population (:meth:`BasePlanner.proposed`).

    :param plan: ``(B, N, A)`` or flattened ``(B, N * A)`` seed plans, inside the bounds
    :param valid: ``(B,)`` booleans, the rows to seed
    :param proposals: ``(B, M, N, A)`` or ``(B, M, N * A)`` plans to try in the first population, or ``None``
    """

    plan: th.Tensor
    valid: th.Tensor
    proposals: th.Tensor | None = None


def as_bound(value: Any, name: str) -> np.ndarray:
    """
    :param value: action bounds, array-like of shape ``(A,)`` (a scalar means ``A = 1``)
    :param name: the argument's name, for the error message
    :return: the bounds as a float64 array of shape ``(A,)``
    :raises ValueError: if they are not a finite 1-D array of numbers
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"`{name}` must be an array-like of numbers of shape (action_dim,), got {value!r}.") from error
    if array.ndim == 0:
        array = array.reshape(1)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"`{name}` must have shape (action_dim,), got shape {array.shape}: flatten the action space bounds.")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"`{name}` must be finite, got {array}: planning needs a bounded action space.")
    return array


def resolve_device(device: th.device | str) -> th.device:
    """``"cuda"`` -> ``cuda:<current>``, so the planner's device compares equal to the devices of CUDA tensors."""
    device = th.device(check_device(device))
    if device.type == "cuda" and device.index is None and th.cuda.is_available():
        device = th.device("cuda", th.cuda.current_device())
    return device


class BasePlanner(ABC):
    """
    Base class of the batched plan optimisers: bounds, plan shape, scoring, random numbers, schedules and result
    assembly. It has no memory: :meth:`plan` searches from scratch every time (see
    :class:`~sb3_pip.common.planners.warm_start.WarmStartPlanner` for the warm-started planners PIP uses).

    The score of a plan is ``sum_n discount**n * values[..., n]`` where ``values = objective(plans)`` are per-step
    values (higher is better); NaN scores count as ``-inf`` (never chosen unless nothing else is available).

    :param action_low: lower bounds of the actions, shape ``(A,)``, finite
    :param action_high: upper bounds of the actions, shape ``(A,)``, finite, ``>= action_low``
    :param plan_length: number of steps ``N`` of a plan
    :param discount: discount factor of the per-step values in the score, in ``(0, 1]``
    :param device: device of all tensors the planner creates (and of the generator passed to :meth:`plan`)
    :param dtype: floating dtype of the plans
    """

    #: The hyper-parameters that accept a schedule, by name, with the smallest value a schedule is floored at: the
    #: population size ``n_particles`` (the same name in every planner) and the number of iterations by default. The
    #: subclass stores each as an attribute of that name (:meth:`set_schedules`); :meth:`update_progress` keeps its
    #: current value in ``current_<name>``.
    schedules: ClassVar[dict[str, int]] = {"n_particles": 1, "n_iterations": 0}
    n_particles: IntSchedule
    n_iterations: IntSchedule
    current_n_particles: int
    current_n_iterations: int

    def __init__(
        self,
        action_low: Any,
        action_high: Any,
        plan_length: int = 5,
        discount: float = 1.0,
        device: th.device | str = "cpu",
        dtype: th.dtype = th.float32,
    ) -> None:
        low = as_bound(action_low, "action_low")
        high = as_bound(action_high, "action_high")
        if low.shape != high.shape:
            raise ValueError(f"`action_low` and `action_high` must have the same shape, got {low.shape} and {high.shape}.")
        if np.any(low > high):
            raise ValueError(f"`action_low` must be <= `action_high` in every dimension, got {low} and {high}.")
        check_int(plan_length, "plan_length", 1, ": a plan needs at least one step")
        check_number(discount, "discount", 0.0, 1.0, low_open=True, hint=": e.g. 0.95, or 1 for the plain sum")
        if not isinstance(dtype, th.dtype) or not dtype.is_floating_point:
            raise ValueError(f"`dtype` must be a floating point dtype, got {dtype}.")
        self.plan_length = int(plan_length)
        self.action_dim = int(low.size)
        self.discount = float(discount)
        self.device = resolve_device(device)
        self.dtype = dtype
        self.action_low = th.as_tensor(low, dtype=dtype, device=self.device)
        self.action_high = th.as_tensor(high, dtype=dtype, device=self.device)

    # ------------------------------------------------------------------ the interface

    @abstractmethod
    def optimize(
        self, objective: Objective, batch_size: int, generator: Generators = None, init: PlanSeed | None = None
    ) -> PlanResult:
        """
        Search the best plan for each of ``batch_size`` start states (runs without autograd).

        :param objective: ``plans (B, P, N, A) -> per-step values (B, P, N)``, higher is better; it must not modify
            ``plans`` in place
        :param batch_size: number ``B`` of independent searches (start states / environments)
        :param generator: source of all random numbers, on the planner's device (``None``: torch's global RNG; a
            sequence: one generator per row, :data:`Generators`)
        :param init: seed plans for the rows where they are valid (``None``: no seed)
        :return: the plans found
        """

    @th.no_grad()
    def plan(
        self,
        objective: Objective,
        batch_size: int,
        generator: Generators = None,
        memory: bool = True,
        proposals: th.Tensor | None = None,
    ) -> PlanResult:
        """
        Search the best plan for each of ``batch_size`` start states, from scratch (runs without autograd).

        :param objective: ``plans (B, P, N, A) -> per-step values (B, P, N)``, higher is better; it must not modify
            ``plans`` in place
        :param batch_size: number ``B`` of independent searches (start states / environments)
        :param generator: source of all random numbers, on the planner's device (``None``: torch's global RNG; a
            sequence: one generator per row, :data:`Generators`)
        :param memory: whether a planner with memory uses it (this one has none)
        :param proposals: ``(B, M, N, A)`` plans to try in the first population (a policy prior's; :meth:`proposed`),
            or ``None``
        :return: the plans found
        """
        batch = self.check_batch_size(batch_size)
        return self.optimize(objective, batch, generator, init=self.with_proposals(None, batch, proposals))

    def with_proposals(self, seed: PlanSeed | None, batch_size: int, proposals: th.Tensor | None) -> PlanSeed | None:
        """``seed`` with ``proposals`` added (a seed of no valid row where there is no warm start); ``seed`` as it
        is without proposals."""
        if proposals is None:
            return seed
        expected = (batch_size, self.plan_length, self.action_dim)
        if proposals.ndim != 4 or (proposals.shape[0], *proposals.shape[2:]) != expected:
            raise ValueError(
                f"`proposals` must have shape (B, M, {self.plan_length}, {self.action_dim}) with B = {batch_size}, "
                f"got {tuple(proposals.shape)}."
            )
        if seed is None:
            plan = th.zeros(batch_size, self.plan_dim, device=self.device, dtype=self.dtype)
            seed = PlanSeed(plan, th.zeros(batch_size, dtype=th.bool, device=self.device))
        return seed._replace(proposals=proposals.to(device=self.device, dtype=self.dtype))

    def set_schedules(self, **values: IntSchedule) -> None:
        """
        Check and store the scheduled hyper-parameters (the names of :attr:`schedules`), then evaluate them at the
        start of training.

        :param values: each hyper-parameter of :attr:`schedules`, an int or a schedule
        :raises ValueError: for a missing, unknown or invalid one
        """
        if set(values) != set(self.schedules):
            raise ValueError(f"{type(self).__name__} schedules {sorted(self.schedules)}, got {sorted(values)}.")
        for name, value in values.items():
            check_int_or_schedule(value, name, self.schedules[name])
            setattr(self, name, value)
        self.update_progress(1.0)

    def update_progress(self, progress_remaining: float) -> None:
        """
        Evaluate the schedules of the hyper-parameters of :attr:`schedules` into ``current_<name>``.

        :param progress_remaining: remaining fraction of training, from 1.0 (start) to 0.0 (end)
        """
        for name, minimum in self.schedules.items():
            setattr(self, f"current_{name}", evaluate_int_schedule(getattr(self, name), progress_remaining, name, minimum))

    def to(self, device: th.device | str) -> BasePlanner:
        """
        Move the planner (all its tensors: bounds, per-dimension settings, memory) to ``device``.

        :param device: the new device
        :return: the planner itself
        """
        self.device = resolve_device(device)
        for name, value in list(vars(self).items()):
            if isinstance(value, th.Tensor):
                setattr(self, name, value.to(self.device))
        return self

    @property
    def plan_dim(self) -> int:
        """Dimension ``D = N * A`` of the flattened plan space."""
        return self.plan_length * self.action_dim

    # ------------------------------------------------------------------ helpers for optimisers

    @staticmethod
    def check_batch_size(batch_size: int) -> int:
        """
        :param batch_size: number of independent searches
        :return: it as an int
        :raises ValueError: unless it is an int >= 1
        """
        return check_int(batch_size, "batch_size", 1)

    def flat_bounds(self) -> tuple[th.Tensor, th.Tensor]:
        """Bounds of the flattened plan space, each ``(D,)`` (plans are flattened step-major)."""
        return self.action_low.repeat(self.plan_length), self.action_high.repeat(self.plan_length)

    def uniform(self, shape: tuple[int, ...], generator: Generators) -> th.Tensor:
        """All uniform ``U[0, 1)`` random numbers of the planners come from here (a hook for tests); ``shape[0]`` is
        the batch, which a sequence of generators draws row by row (:data:`Generators`)."""
        return self._draw(th.rand, shape, generator)

    def normal(self, shape: tuple[int, ...], generator: Generators) -> th.Tensor:
        """All standard normal random numbers of the planners come from here (a hook for tests); ``shape[0]`` is the
        batch, which a sequence of generators draws row by row (:data:`Generators`)."""
        return self._draw(th.randn, shape, generator)

    def _draw(self, sample: Callable[..., th.Tensor], shape: tuple[int, ...], generator: Generators) -> th.Tensor:
        if generator is None or isinstance(generator, th.Generator):
            return sample(shape, generator=generator, device=self.device, dtype=self.dtype)
        if len(generator) != shape[0]:
            raise ValueError(f"{len(generator)} generators for a batch of {shape[0]} rows: pass one per row.")
        if shape[0] == 0:
            return th.empty(shape, device=self.device, dtype=self.dtype)
        rows = [sample(shape[1:], generator=row, device=self.device, dtype=self.dtype) for row in generator]
        return th.stack(rows)

    def uniform_plans(self, batch_size: int, count: int, generator: Generators) -> th.Tensor:
        """
        :param batch_size: ``B``
        :param count: plans per row ``P``
        :param generator: the random numbers' source
        :return: ``(B, P, D)`` flattened plans drawn uniformly in the bounds
        """
        low, high = self.flat_bounds()
        return low + (high - low) * self.uniform((batch_size, count, self.plan_dim), generator)

    def gaussian_plans(self, mean: th.Tensor, std: th.Tensor, count: int, generator: Generators) -> th.Tensor:
        """
        A population around a diagonal Gaussian per row: the mean itself, then ``count - 1`` draws of
        ``N(mean, std**2)``, all clipped to the bounds.

        :param mean: ``(B, D)`` means
        :param std: ``(B, D)`` standard deviations
        :param count: population size ``P`` (>= 1)
        :param generator: the random numbers' source
        :return: ``(B, P, D)`` flattened plans, the mean first
        """
        low, high = self.flat_bounds()
        noise = self.normal((mean.shape[0], count - 1, self.plan_dim), generator)
        samples = th.cat([mean[:, None], mean[:, None] + std[:, None] * noise], dim=1)
        return th.clamp(samples, low, high)

    def centre(self, batch_size: int) -> th.Tensor:
        """``(B, D)`` the centre of the bounds, for every row."""
        low, high = self.flat_bounds()
        return ((low + high) / 2).expand(batch_size, self.plan_dim).clone()

    def seeded(self, rows: th.Tensor, init: PlanSeed | None) -> th.Tensor:
        """
        :param rows: ``(B, D)`` flattened plans, one per row
        :param init: seed plans and their validity (``None``: no seed)
        :return: ``rows`` with the valid seeds in place of their rows
        """
        if init is None:
            return rows
        seed = init.plan.reshape(rows.shape[0], self.plan_dim).to(rows)
        return th.where(init.valid.to(device=rows.device, dtype=th.bool)[:, None], seed, rows)

    def proposed(self, population: th.Tensor, init: PlanSeed | None) -> th.Tensor:
        """
        :param population: ``(B, P, D)`` flattened candidate plans of a first iteration
        :param init: the seed of the search, whose ``proposals`` ``(B, M, ...)`` take the place of the last
            ``min(M, P - 1)`` candidates (clipped to the bounds; the first candidate, which a warm start may hold,
            stays); ``None`` or no proposals: ``population`` as it is
        :return: the population with the proposals in
        """
        if init is None or init.proposals is None:
            return population
        batch, particles, dim = population.shape
        n_proposed = min(init.proposals.shape[1], particles - 1)
        if n_proposed <= 0:
            return population
        low, high = self.flat_bounds()
        proposals = init.proposals.reshape(batch, -1, dim)[:, :n_proposed].to(population)
        return th.cat((population[:, : particles - n_proposed], th.clamp(proposals, low, high)), dim=1)

    def score(self, objective: Objective, plans: th.Tensor) -> th.Tensor:
        """
        Discounted score of plans.

        :param objective: the objective
        :param plans: ``(B, P, N, A)`` or flattened ``(B, P, D)`` plans
        :return: ``(B, P)`` scores ``sum_n discount**n * values[..., n]``, NaN replaced by ``-inf``
        """
        batch, particles = plans.shape[:2]
        values = objective(plans.view(batch, particles, self.plan_length, self.action_dim))
        values = th.as_tensor(values)
        expected = (batch, particles, self.plan_length)
        if tuple(values.shape) != expected:
            raise ValueError(
                f"The objective must return per-step values of shape (B, P, N) = {expected}, got {tuple(values.shape)}."
            )
        scores = self.discounted_sum(values.to(device=self.device, dtype=self.dtype))
        return th.where(th.isnan(scores), th.full_like(scores, -math.inf), scores)

    def discounted_sum(self, values: th.Tensor) -> th.Tensor:
        """``sum_n discount**n * values[..., n]`` of per-step values ``(..., N)``: ``(...)`` (differentiable; the
        score of :meth:`score` before NaN becomes ``-inf``)."""
        weights = self.discount ** th.arange(values.shape[-1], device=values.device, dtype=values.dtype)
        return (values * weights).sum(dim=-1)

    @staticmethod
    def top_k(plans: th.Tensor, values: th.Tensor, k: int) -> tuple[th.Tensor, th.Tensor]:
        """
        :param plans: ``(B, P, D)`` flattened plans
        :param values: ``(B, P)`` their scores
        :param k: how many to keep (``<= P``)
        :return: ``(B, k, D)`` the ``k`` best plans of each row, best first, and ``(B, k)`` their scores
        """
        top = values.topk(k, dim=-1)
        batch, _, dim = plans.shape
        return plans.gather(1, top.indices[..., None].expand(batch, k, dim)), top.values

    @staticmethod
    def keep_best(
        best_plan: th.Tensor, best_value: th.Tensor, plans: th.Tensor, values: th.Tensor
    ) -> tuple[th.Tensor, th.Tensor]:
        """
        The best plan seen so far per row, updated with a new population (strictly better scores only).

        :param best_plan: ``(B, D)`` best plans so far
        :param best_value: ``(B,)`` their scores (``-inf`` before the first population)
        :param plans: ``(B, P, D)`` the new population
        :param values: ``(B, P)`` its scores
        :return: the updated ``best_plan`` and ``best_value``
        """
        rows = th.arange(plans.shape[0], device=plans.device)
        top = values.argmax(dim=-1)
        top_value = values[rows, top]
        better = top_value > best_value
        return th.where(better[:, None], plans[rows, top], best_plan), th.where(better, top_value, best_value)

    def result_at(self, plans: th.Tensor, values: th.Tensor, best_idx: th.Tensor, last_values: th.Tensor) -> PlanResult:
        """
        The result whose best plan is a member of the candidate set.

        :param plans: ``(B, P, D)`` the candidate set
        :param values: ``(B, P)`` its scores
        :param best_idx: ``(B,)`` the index of the chosen plan of each row
        :param last_values: ``(B, P')`` the scores of the last objective call (for ``mean_value``)
        :return: the assembled result
        """
        batch = plans.shape[0]
        rows = th.arange(batch, device=plans.device)
        best_plan = plans[rows, best_idx].reshape(batch, self.plan_length, self.action_dim)
        return self.make_result(best_plan, values[rows, best_idx], last_values.mean(dim=-1), plans, values)

    def make_result(
        self,
        best_plan: th.Tensor,
        best_value: th.Tensor,
        mean_value: th.Tensor,
        plans: th.Tensor,
        values: th.Tensor,
        warm_plan: th.Tensor | None = None,
    ) -> PlanResult:
        """
        Assemble a result (copies of the tensors, so the optimiser's buffers can be reused).

        :param best_plan: ``(B, N, A)`` or ``(B, D)`` the plan to execute
        :param best_value: ``(B,)`` its score
        :param mean_value: ``(B,)`` mean score of the last objective call
        :param plans: ``(B, P, D)`` or ``(B, P, N, A)`` the final candidate set
        :param values: ``(B, P)`` its scores
        :param warm_plan: the plan to warm start from (``None``: ``best_plan``)
        :return: the result
        """
        batch, particles = plans.shape[:2]
        shape = (batch, self.plan_length, self.action_dim)
        best = best_plan.reshape(shape).clone()
        return PlanResult(
            actions=best[:, 0].clone(),
            best_plan=best,
            best_value=best_value.clone(),
            mean_value=mean_value,
            plans=plans.reshape(batch, particles, self.plan_length, self.action_dim).clone(),
            values=values.clone(),
            warm_plan=best if warm_plan is None else warm_plan.reshape(shape).clone(),
        )
