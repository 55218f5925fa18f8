"""
Warm-start memory of the planners: the plan of the previous search, shifted by one step, seeds the next one.

:class:`WarmStartPlanner` adds that memory to any optimiser (a :class:`~sb3_pip.common.planners.base.BasePlanner`):
its :meth:`~WarmStartPlanner.plan` seeds :meth:`~sb3_pip.common.planners.base.BasePlanner.optimize` from the memory
and keeps the result's ``warm_plan``. The optimiser decides how it uses the seed (PSO: particle 0; CEM, MPPI: the
initial mean).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th

from sb3_pip.common.planners.base import BasePlanner, Generators, Objective, PlanResult, PlanSeed

__all__ = ["WarmStartPlanner", "shift_plans"]


def shift_plans(plans: th.Tensor) -> th.Tensor:
    """
    :param plans: ``(B, N, A)`` plans
    :return: the plans shifted left by one step, their last action repeated (the plan of the next time step)
    """
    return th.cat([plans[:, 1:], plans[:, -1:]], dim=1)


class WarmStartPlanner(BasePlanner):
    """
    A batched plan optimiser with warm-start memory.

    After each :meth:`plan` call the result's ``warm_plan`` (the best plan for PSO and CEM) of every batch row is
    kept in :attr:`warm_plan`. At the next call with the same batch size, that plan shifted left by one step (its last
    action repeated) seeds the search. A different batch size drops the memory; :meth:`reset` drops it for all rows or
    for the rows of a mask (e.g. the environments whose episode just ended). Rows that were reset are marked invalid in
    :attr:`warm_valid`; assigning :attr:`warm_plan` marks all its rows valid. :meth:`~BasePlanner.to` moves the memory
    with the planner's other tensors.

    :param action_low: lower bounds of the actions, shape ``(A,)``, finite
    :param action_high: upper bounds of the actions, shape ``(A,)``, finite, ``>= action_low``
    :param warm_start: whether to seed each search with the previous plan, shifted by one step
    :param options: the settings every planner shares, by keyword: ``plan_length``, ``discount``, ``device`` and
        ``dtype`` of :class:`~sb3_pip.common.planners.base.BasePlanner`
    """

    def __init__(self, action_low: Any, action_high: Any, *, warm_start: bool = True, **options: Any) -> None:
        super().__init__(action_low, action_high, **options)
        if not isinstance(warm_start, (bool, np.bool_)) and warm_start not in (0, 1):
            raise ValueError(f"`warm_start` must be True or False, got {warm_start!r}.")
        self.warm_start = bool(warm_start)
        self._warm_plan: th.Tensor | None = None
        #: ``(B,)`` booleans: rows of :attr:`warm_plan` that may seed the next search (``None`` without memory)
        self.warm_valid: th.Tensor | None = None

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
        Search the best plan for each of ``batch_size`` start states, seeded from the memory (runs without autograd).

        :param objective: ``plans (B, P, N, A) -> per-step values (B, P, N)``, higher is better; it must not modify
            ``plans`` in place
        :param batch_size: number ``B`` of independent searches (start states / environments)
        :param generator: source of all random numbers, on the planner's device (``None``: torch's global RNG; a
            sequence: one generator per row, :data:`~sb3_pip.common.planners.base.Generators`)
        :param memory: ``False``: a search from scratch that neither reads nor changes the memory
        :param proposals: ``(B, M, N, A)`` plans to try in the first population besides the warm start (a policy
            prior's; :meth:`~sb3_pip.common.planners.base.BasePlanner.proposed`), or ``None``
        :return: the plans found (see the optimiser's :meth:`optimize`)
        """
        batch = self.check_batch_size(batch_size)
        if not memory:
            return self.optimize(objective, batch, generator, init=self.with_proposals(None, batch, proposals))
        init = self.with_proposals(self.warm_seed(batch), batch, proposals)
        result = self.optimize(objective, batch, generator, init=init)
        if self.warm_start:
            self.warm_plan = result.best_plan if result.warm_plan is None else result.warm_plan
        return result

    def warm_seed(self, batch_size: int) -> PlanSeed | None:
        """
        Seed of the next search from the memory.

        :param batch_size: batch size of the coming search (a different one drops the memory)
        :return: ``None`` (no warm start, no memory) or the remembered plans shifted by one step, clipped to the
            bounds, with their validity
        """
        if not self.warm_start or self._warm_plan is None or self.warm_valid is None:
            return None
        if self._warm_plan.shape[0] != batch_size:
            self.warm_plan = None
            return None
        shifted = th.clamp(shift_plans(self._warm_plan), self.action_low, self.action_high)
        return PlanSeed(shifted.reshape(batch_size, self.plan_dim), self.warm_valid)

    def reset(self, mask: th.Tensor | np.ndarray | None = None) -> None:
        """
        Forget the warm-start memory.

        :param mask: ``(B,)`` booleans, the rows to forget (e.g. the ``dones`` of a vectorised environment);
            ``None`` forgets all rows. A mask whose length differs from the memory's batch size forgets all rows
            (it comes with a batch of another size, for which the memory is dropped anyway).
        """
        if mask is None:
            self.warm_plan = None
            return
        if self._warm_plan is None or self.warm_valid is None:
            return
        mask_t = th.as_tensor(np.asarray(mask) if not isinstance(mask, th.Tensor) else mask, device=self.device)
        mask_t = mask_t.to(dtype=th.bool).reshape(-1)
        if mask_t.shape[0] != self.warm_valid.shape[0]:
            self.warm_plan = None
            return
        self.warm_valid = self.warm_valid & ~mask_t

    @property
    def warm_plan(self) -> th.Tensor | None:
        """``(B, N, A)`` plans kept from the previous :meth:`plan` call (``None`` when there is no memory)."""
        return self._warm_plan

    @warm_plan.setter
    def warm_plan(self, plan: th.Tensor | np.ndarray | None) -> None:
        if plan is None:
            self._warm_plan = None
            self.warm_valid = None
            return
        plan_t = th.as_tensor(plan).to(device=self.device, dtype=self.dtype).clone()
        if plan_t.ndim != 3 or tuple(plan_t.shape[1:]) != (self.plan_length, self.action_dim):
            raise ValueError(
                f"`warm_plan` must have shape (B, {self.plan_length}, {self.action_dim}), got {tuple(plan_t.shape)}."
            )
        self._warm_plan = plan_t
        self.warm_valid = th.ones(plan_t.shape[0], dtype=th.bool, device=self.device)
