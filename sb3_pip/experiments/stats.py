"""
Statistics of experiments: smoothed curves, episodes to a threshold, and aggregates over seeds (interquartile mean
with a percentile-bootstrap confidence interval, through scipy).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np


def moving_average(values: Sequence[float], window: int) -> np.ndarray:
    """
    Trailing moving average that expands at the start.

    :param values: the series, e.g. training returns in episode order
    :param window: how many values each mean covers at most
    :return: element ``i`` is the mean of ``values[max(0, i - window + 1) : i + 1]`` (from ``window - 1`` on, every
        mean covers ``window`` values)
    """
    if window < 1:
        raise ValueError(f"window must be at least 1, got {window}")
    x = np.asarray(values, dtype=float)
    cumsum = np.concatenate(([0.0], np.cumsum(x)))
    end = np.arange(1, len(x) + 1)
    start = np.maximum(0, end - window)
    return (cumsum[end] - cumsum[start]) / (end - start)


def final_mean(values: Sequence[float], fraction: float = 0.1) -> float:
    """
    The mean of the last ``fraction`` of a series, e.g. the final training return over the last 10% of episodes.

    :param values: the series (not empty)
    :param fraction: the share of values at the end; their count is rounded up, and at least 1
    """
    x = np.asarray(values, dtype=float)
    return float(x[-max(1, math.ceil(fraction * len(x))) :].mean())


def first_reaching(x: Sequence[float], y: Sequence[float], threshold: float) -> float | None:
    """
    Where a curve first reaches a threshold, e.g. the episodes to 90% evaluation success.

    :param x: the curve's abscissae, e.g. training episodes
    :param y: its values at ``x``
    :param threshold: the value to reach (``y >= threshold``)
    :return: the first ``x`` whose ``y`` reaches ``threshold``; ``None`` if none does
    """
    hits = np.flatnonzero(np.asarray(y, dtype=float) >= threshold)
    return np.asarray(x)[hits[0]].item() if hits.size else None


def first_return_reaching(returns: Sequence[float], target: float, window: int) -> int | None:
    """
    The first episode count ``e >= window`` whose last ``window`` training returns average at least ``target``.

    :param returns: training returns in episode order
    :param target: the mean return to reach (up to a rounding tolerance of ``1e-9``)
    :param window: how many of the latest returns each mean covers
    :return: the episode count, ``None`` if no window of ``window`` episodes reaches ``target``
    """
    averages = moving_average(returns, window)[window - 1 :]
    return first_reaching(np.arange(window, len(returns) + 1), averages, target - 1e-9)


def mean_and_band(curves: Sequence[Sequence[float]], low: float = 5, high: float = 95) -> tuple[np.ndarray, ...]:
    """
    The mean of curves and a percentile band around it, over curves cut to the shortest.

    :param curves: one curve per run (seed)
    :param low: lower percentile of the band (0: the lowest curve)
    :param high: upper percentile (100: the highest curve); percentiles interpolate linearly
    :return: the mean, the lower and the upper edge
    """
    length = min(len(curve) for curve in curves)
    stacked = np.stack([np.asarray(curve, dtype=float)[:length] for curve in curves])
    band_low, band_high = np.percentile(stacked, [low, high], axis=0)
    return stacked.mean(axis=0), band_low, band_high


def steps_to_episodes(timesteps: Sequence[int], episode_lengths: Sequence[int]) -> np.ndarray:
    """
    Episodes completed by each step count.

    :param timesteps: environment step counts, e.g. those of evaluations
    :param episode_lengths: lengths of the training episodes in order (Monitor's ``l``)
    :return: the number of episodes finished within each step count
    """
    return np.searchsorted(np.cumsum(episode_lengths), np.asarray(timesteps), side="right")


def iqm(values: Any, axis: int = -1) -> np.ndarray:
    """
    Interquartile mean: the mean after cutting ``int(n / 4)`` values from each end (``scipy.stats.trim_mean(x, 0.25)``).

    :param values: an array of values, e.g. one per seed
    :param axis: the axis to aggregate
    """
    from scipy.stats import trim_mean

    return np.asarray(trim_mean(np.asarray(values, dtype=float), 0.25, axis=axis))


def bootstrap_ci(
    values: Sequence[float],
    statistic: Callable[..., Any] = iqm,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """
    Percentile-bootstrap confidence interval of a statistic over runs (``scipy.stats.bootstrap``, resampling the runs
    with replacement). One value gives the point ``(v, v)``.

    :param values: one value per run (seed)
    :param statistic: a function of an array and ``axis=``
    :param reps: bootstrap resamples
    :param confidence: the interval's coverage
    :param seed: seed of the resampling generator (the same values give the same interval)
    :return: the interval's lower and upper end
    """
    from scipy.stats import bootstrap

    x = np.asarray(values, dtype=float)
    if x.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    if x.size == 1:
        return float(x[0]), float(x[0])
    result = bootstrap(
        (x,),
        statistic,
        n_resamples=reps,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


def aggregate(values: Sequence[float | None], reps: int = 2000) -> dict[str, Any]:
    """
    The interquartile mean over seeds with its 95% bootstrap interval; ``None`` values (e.g. a threshold never reached)
    are left out and counted.

    :param values: one value per seed, ``None`` where the seed has none
    :param reps: bootstrap resamples
    :return: ``iqm`` and ``ci`` (``None`` without values), ``per_seed`` (``values``) and ``n`` (how many are not ``None``)
    """
    present = [v for v in values if v is not None]
    return {
        "iqm": float(iqm(present)) if present else None,
        "ci": bootstrap_ci(present, reps=reps) if present else None,
        "per_seed": list(values),
        "n": len(present),
    }
