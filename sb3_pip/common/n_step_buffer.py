"""n-step replay samples that keep each step's next observation: a reward that is a function of the observation
(the intrinsic reward) is then summed over the n steps with the same discounts as the environment's rewards."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch as th
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["StepwiseNStepReplayBuffer", "StepwiseNStepSamples"]


class StepwiseNStepSamples(NamedTuple):
    """SB3's n-step ``ReplayBufferSamples`` (the same first six fields, the same values), and per step ``k`` of the
    n steps: the observation after it and its discount."""

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    dones: th.Tensor
    rewards: th.Tensor
    discounts: th.Tensor
    #: ``(batch, n_steps, *obs_shape)``: the observation after step ``k`` (after the episode's end: another episode's)
    step_next_observations: th.Tensor
    #: ``(batch, n_steps)``: ``gamma ** k`` up to the step that ends the episode or is its last stored step, then 0
    step_discounts: th.Tensor


class StepwiseNStepReplayBuffer(NStepReplayBuffer):
    """
    SB3's ``NStepReplayBuffer`` whose samples (:class:`StepwiseNStepSamples`) also hold each step's next observation
    and discount. The n-step return, the bootstrap discount, the last next observation and the done flag are SB3's,
    drawn with the same random numbers, so a seeded run samples what SB3's buffer samples. PIP uses it for
    ``n_steps > 1`` with an intrinsic reward (with a ``Box`` observation space and no ``replay_buffer_class`` of the
    user's).
    """

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> StepwiseNStepSamples:  # type: ignore[override]
        env_indices = np.random.randint(0, self.n_envs, size=batch_inds.shape)
        offsets = np.arange(self.n_steps)
        rows = (batch_inds[:, None] + offsets) % self.buffer_size  # (batch, n_steps)
        cols = env_indices[:, None]
        # The newest stored step ends every sequence that reaches it (the slot after it holds older data), for as
        # long as these samples are drawn
        newest = self.pos - 1
        kept = self.timeouts[newest].copy()
        self.timeouts[newest] = np.logical_or(kept, np.logical_not(self.dones[newest]))
        try:
            ends = np.logical_or(self.dones[rows, cols], self.timeouts[rows, cols])
            last_step = np.where(ends.any(axis=1), ends.argmax(axis=1), self.n_steps - 1)  # (batch,)
            final_rows = rows[np.arange(len(rows)), last_step]
            final_dones = self.dones[final_rows, env_indices] * (1.0 - self.timeouts[final_rows, env_indices])
        finally:
            self.timeouts[newest] = kept
        counted = offsets[None, :] <= last_step[:, None]
        step_discounts = (self.gamma ** offsets.astype(np.float32))[None, :] * counted
        rewards = self._normalize_reward(self.rewards[rows, cols], env)
        returns = (rewards * step_discounts).sum(axis=1, keepdims=True)
        bootstrap = self.gamma ** counted.sum(axis=1, keepdims=True).astype(np.float32)
        return StepwiseNStepSamples(
            observations=self.to_torch(self._normalize_obs(self.observations[batch_inds, env_indices], env)),  # type: ignore[arg-type]
            actions=self.to_torch(self.actions[batch_inds, env_indices]),
            next_observations=self.to_torch(self._normalize_obs(self.next_observations[final_rows, env_indices], env)),  # type: ignore[arg-type]
            dones=self.to_torch(final_dones[:, None].astype(np.float32)),
            rewards=self.to_torch(returns.astype(np.float32)),
            discounts=self.to_torch(bootstrap),
            step_next_observations=self.to_torch(self._normalize_obs(self.next_observations[rows, cols], env)),  # type: ignore[arg-type]
            step_discounts=self.to_torch(step_discounts.astype(np.float32)),
        )
