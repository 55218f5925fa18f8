"""Curves and statistics of ``sb3-pip reproduce``: smoothing, percentile bands, IQM and bootstrap intervals."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from sb3_pip.reproduce.runs import PAPER_EPISODES, PAPER_SMOOTHING


def smoothing_window(episodes: int) -> int:
    """The paper's 1000-episode window scaled to ``episodes`` (of its 20,000), at least 10, at most ``episodes``."""
    return max(1, min(episodes, max(10, round(PAPER_SMOOTHING * episodes / PAPER_EPISODES))))


def moving_average(values: Sequence[float], window: int) -> np.ndarray:
    """Trailing moving average: element ``i`` is the mean of ``values[max(0, i - window + 1) : i + 1]``."""
    if window < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    x = np.asarray(values, dtype=float)
    cumsum = np.concatenate(([0.0], np.cumsum(x)))
    end = np.arange(1, len(x) + 1)
    start = np.maximum(0, end - window)
    return (cumsum[end] - cumsum[start]) / (end - start)


def mean_and_band(curves: Sequence[Sequence[float]], low: float = 5, high: float = 95) -> tuple[np.ndarray, ...]:
    """Mean and the ``low``-``high`` percentile band (linear interpolation) over curves cut to the shortest."""
    length = min(len(curve) for curve in curves)
    stacked = np.stack([np.asarray(curve, dtype=float)[:length] for curve in curves])
    band_low, band_high = np.percentile(stacked, [low, high], axis=0)
    return stacked.mean(axis=0), band_low, band_high


def steps_to_episodes(timesteps: Sequence[int], episode_lengths: Sequence[int]) -> np.ndarray:
    """Episodes completed by each step count, from the lengths of the episodes in order (Monitor's ``l``)."""
    return np.searchsorted(np.cumsum(episode_lengths), np.asarray(timesteps), side="right")


def iqm(values: Any, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean after cutting ``int(n / 4)`` values from each end (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.sort(np.asarray(values, dtype=float), axis=axis)
    n = x.shape[axis]
    cut = int(0.25 * n)
    return np.take(x, np.arange(cut, n - cut), axis=axis).mean(axis=axis)


def bootstrap_ci(
    values: Sequence[float],
    statistic: Callable[..., Any] = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """
    Percentile-bootstrap confidence interval of ``statistic`` (rliable's method for one task: resample the runs).

    :param values: one value per run (seed)
    :param statistic: a function of an array and ``axis=``
    :param reps: bootstrap resamples
    :param confidence: the interval's coverage
    :param seed: seed of the resampling generator (the same values give the same interval)
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    rng = np.random.default_rng(seed)
    stats = statistic(x[rng.integers(0, x.size, size=(reps, x.size))], axis=-1)
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(stats, [tail, 100 - tail])
    return float(low), float(high)
