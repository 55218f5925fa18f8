"""Local-best particle swarm optimisation over plans, a re-implementation of pyswarms 1.3.0's ``LocalBestPSO``."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch as th

from sb3_pip.common.planners.base import Objective, PlanResult, PlanSeed
from sb3_pip.common.planners.schedules import IntSchedule, check_at_most, check_int, check_number
from sb3_pip.common.planners.warm_start import WarmStartPlanner

__all__ = ["PSOPlanner"]


class PSOPlanner(WarmStartPlanner):
    """
    Local-best particle swarm optimisation over plans (pyswarms 1.3.0 ``LocalBestPSO``, ``p=2``, ``bh="nearest"``),
    the optimiser of the paper.

    Positions are flattened plans of dimension ``D = N * A``, initially uniform in the bounds. Each iteration:

    1. evaluate the current positions;
    2. update the personal bests (strictly better scores only);
    3. neighbourhood of each particle: its ``n_neighbors`` nearest particles (Euclidean distance between the current
       positions, itself included), recomputed every iteration; its neighbourhood best is the best personal best among
       them;
    4. ``v <- w v + c1 r1 (pbest - x) + c2 r2 (nbest - x)`` with ``r1, r2 ~ U(0, 1)`` per particle and component
       (drawn in that order), ``x <- x + v``, and coordinates outside the bounds are put on the nearest bound (no
       velocity clamp).

    The result is the best personal best.

    ``pyswarms_compatible=True`` reproduces pyswarms exactly (given the same random numbers): initial velocities
    ``U(0, 1)`` whatever the bounds (pyswarms' default ``velocity_clamp=None``, which biases a small swarm upwards), and
    the move made in the last iteration is never evaluated (``n_iterations`` objective calls); with
    ``n_iterations == 0`` it returns particle 0 of the uniform initial swarm, like pyswarms.

    The default mode differs in two ways: initial velocities are ``U(-1, 1) * (high - low) / 2`` per component
    (symmetric, and scaled to the action range), and the positions reached by the last move are evaluated as well
    (``n_iterations + 1`` objective calls), so no move is wasted; with ``n_iterations == 0`` the best of the uniform
    initial plans is returned (random shooting; with one particle, a uniformly random plan).

    Warm start: particle 0 starts at the previous best plan shifted by one step. With ``n_iterations == 0`` the seed
    is not used, so ``n_particles=1, n_iterations=0`` is a uniformly random policy.

    :param action_low: lower bounds of the actions, shape ``(A,)``
    :param action_high: upper bounds of the actions, shape ``(A,)``
    :param n_particles: swarm size ``P``, an int >= 1 or a schedule of ``progress_remaining`` (rounded, at least 1)
    :param n_iterations: number of PSO iterations, an int >= 0 or a schedule (rounded, at least 0)
    :param c1: cognitive coefficient (attraction to the personal best), >= 0
    :param c2: social coefficient (attraction to the neighbourhood best), >= 0
    :param w: inertia weight, >= 0
    :param n_neighbors: neighbourhood size ``k`` (``k = 1``: independent particles; ``k = P``: global best PSO);
        with a schedule of ``n_particles`` the effective value is ``min(n_neighbors, current particles)``
    :param pyswarms_compatible: reproduce pyswarms' initial velocities and its unevaluated last move (see above)
    :param options: by keyword, ``plan_length``, ``discount``, ``device``, ``dtype`` and ``warm_start`` (particle 0
        starts at the previous best plan shifted by one step) of
        :class:`~sb3_pip.common.planners.warm_start.WarmStartPlanner`
    """

    def __init__(
        self,
        action_low: Any,
        action_high: Any,
        n_particles: IntSchedule = 50,
        n_iterations: IntSchedule = 3,
        *,
        c1: float = 1.4,
        c2: float = 1.4,
        w: float = 0.7,
        n_neighbors: int = 20,
        pyswarms_compatible: bool = False,
        **options: Any,
    ) -> None:
        super().__init__(action_low, action_high, **options)
        self.set_schedules(n_particles=n_particles, n_iterations=n_iterations)
        self.n_neighbors = check_int(n_neighbors, "n_neighbors", 1, ": a particle is its own neighbour")
        check_at_most(self.n_neighbors, "n_neighbors", n_particles, "n_particles")
        self.c1 = check_number(c1, "c1", 0.0)
        self.c2 = check_number(c2, "c2", 0.0)
        self.w = check_number(w, "w", 0.0)
        if not isinstance(pyswarms_compatible, (bool, np.bool_)):
            raise ValueError(f"`pyswarms_compatible` must be True or False, got {pyswarms_compatible!r}.")
        self.pyswarms_compatible = bool(pyswarms_compatible)

    @property
    def current_n_neighbors(self) -> int:
        """Effective neighbourhood size ``min(n_neighbors, current_n_particles)``."""
        return min(self.n_neighbors, self.current_n_particles)

    def _neighbourhood_best(self, position: th.Tensor, pbest_pos: th.Tensor, pbest_val: th.Tensor) -> th.Tensor:
        """
        Best personal best among the ``k`` nearest particles (by current position) of every particle.

        :param position: ``(B, P, D)`` current positions
        :param pbest_pos: ``(B, P, D)`` personal best positions
        :param pbest_val: ``(B, P)`` personal best scores
        :return: ``(B, P, D)`` neighbourhood best positions
        """
        batch, particles, dim = position.shape
        k = self.current_n_neighbors
        if k == 1:
            return pbest_pos
        if k == particles:
            best = pbest_val.argmax(dim=-1)  # everyone's neighbourhood is the whole swarm
            best_j = best[:, None].expand(batch, particles)
        else:
            # Exact distances (the matrix-product shortcut could reorder near ties); self always first.
            dist = th.cdist(position, position, compute_mode="donot_use_mm_for_euclid_dist")
            dist.diagonal(dim1=-2, dim2=-1).fill_(-1.0)
            neighbours = dist.topk(k, dim=-1, largest=False, sorted=True).indices  # (B, P, k), nearest first
            neighbour_val = pbest_val[:, None, :].expand(batch, particles, particles).gather(2, neighbours)
            best_j = neighbours.gather(2, neighbour_val.argmax(dim=-1, keepdim=True)).squeeze(-1)  # (B, P)
        return pbest_pos.gather(1, best_j[..., None].expand(batch, particles, dim))

    @th.no_grad()
    def optimize(
        self, objective: Objective, batch_size: int, generator: th.Generator | None = None, init: PlanSeed | None = None
    ) -> PlanResult:
        """
        Run the swarm for each of ``batch_size`` start states (runs without autograd).

        :param objective: ``plans (B, P, N, A) -> per-step values (B, P, N)``, higher is better; it must not modify
            ``plans`` in place
        :param batch_size: number ``B`` of independent swarms (start states / environments)
        :param generator: source of all random numbers, on the planner's device (``None``: torch's global RNG)
        :param init: seeds of particle 0, and proposals in place of the last particles (unused with
            ``n_iterations == 0``)
        :return: the best personal best; ``plans`` / ``values`` are the personal bests and their scores
        """
        batch = self.check_batch_size(batch_size)
        particles, iterations, dim = self.current_n_particles, self.current_n_iterations, self.plan_dim
        low, high = self.flat_bounds()
        span = high - low

        position = self.uniform_plans(batch, particles, generator)
        if iterations > 0:
            position[:, 0] = self.seeded(position[:, 0], init)
            position = self.proposed(position, init)
        if self.pyswarms_compatible:
            velocity = self.uniform((batch, particles, dim), generator)
        else:
            velocity = (self.uniform((batch, particles, dim), generator) - 0.5) * span

        if iterations == 0:
            values = self.score(objective, position)
            if self.pyswarms_compatible:
                best_idx = th.zeros(batch, dtype=th.long, device=self.device)
            else:
                best_idx = values.argmax(dim=-1)
            return self.result_at(position, values, best_idx, values)

        pbest_pos = position.clone()
        pbest_val = th.full((batch, particles), -math.inf, device=self.device, dtype=self.dtype)
        for i in range(iterations):
            values = self.score(objective, position)
            improved = values > pbest_val
            pbest_pos = th.where(improved[..., None], position, pbest_pos)
            pbest_val = th.where(improved, values, pbest_val)
            if self.pyswarms_compatible and i == iterations - 1:
                break  # pyswarms moves once more but never evaluates that move: it cannot change the result
            nbest_pos = self._neighbourhood_best(position, pbest_pos, pbest_val)
            r1 = self.uniform((batch, particles, dim), generator)
            r2 = self.uniform((batch, particles, dim), generator)
            velocity = self.w * velocity + self.c1 * r1 * (pbest_pos - position) + self.c2 * r2 * (nbest_pos - position)
            position = th.clamp(position + velocity, low, high)
        if not self.pyswarms_compatible:
            values = self.score(objective, position)
            improved = values > pbest_val
            pbest_pos = th.where(improved[..., None], position, pbest_pos)
            pbest_val = th.where(improved, values, pbest_val)
        return self.result_at(pbest_pos, pbest_val, pbest_val.argmax(dim=-1), values)
