"""The fixed map of a ``Box``'s values onto ``[-1, 1]`` that the learned reward and termination models apply to their
inputs: rebuilt from the space, so nothing to fit or save."""

from __future__ import annotations

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_pip.common.features.rbf import HUGE_BOUND

__all__ = ["box_scaling"]


def box_scaling(space: spaces.Box) -> tuple[th.Tensor, th.Tensor]:
    """Centre and half-width of the bounded dimensions of a box; 0 and 1 where a bound is infinite or beyond
    ``HUGE_BOUND`` (a Box declared with float32-max bounds), whose inputs would otherwise shrink to nothing.
    ``(x - centre) / half`` maps the bounded dimensions onto ``[-1, 1]`` and leaves the others as they are."""
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    bounded = (np.abs(low) <= HUGE_BOUND) & (np.abs(high) <= HUGE_BOUND) & (high > low)  # False for inf and NaN
    low, high = np.where(bounded, low, -1.0), np.where(bounded, high, 1.0)
    center, half = 0.5 * (low + high), 0.5 * (high - low)
    return th.as_tensor(center, dtype=th.float32), th.as_tensor(half, dtype=th.float32)
