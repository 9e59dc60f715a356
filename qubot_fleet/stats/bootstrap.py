"""The one bootstrap: the percentile interval, read as order statistics.

Why the percentile interval and not BCa: the study's samples are censored (a seed that
never converged is +inf), and BCa's jackknife acceleration is undefined as soon as one
value is infinite, while order statistics carry +inf through ("not reached within the
horizon"). Why order statistics and not interpolation: interpolating between a finite
resample and +inf gives +inf or nan by accident of position; the (1 - level)/2 and
(1 + level)/2 order statistics are always one of the resampled values.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["DEFAULT_BOOTSTRAP", "bootstrap_ci", "bootstrap_mean", "bootstrap_stats"]

DEFAULT_BOOTSTRAP = 2000  # resamples (B) for every interval the package prints

Seed = int | np.random.Generator


def bootstrap_stats(
    x: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = np.median,
    resamples: int = DEFAULT_BOOTSTRAP,
    seed: Seed = 0,
) -> np.ndarray:
    """The statistic of ``resamples`` resamples (with replacement, same size) of x; the
    draws come from ``seed`` (an int, or the caller's own Generator to share its stream)."""
    data = np.asarray(x, dtype=float)
    if data.size == 0:
        raise ValueError("bootstrap needs at least one value")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    picks = rng.integers(0, data.size, size=(int(resamples), data.size))
    if statistic is np.median or statistic is np.mean:  # row by row the same numbers, in one call
        return np.asarray(statistic(data[picks], axis=1), dtype=float)
    return np.array([statistic(data[row]) for row in picks], dtype=float)


def bootstrap_ci(
    x: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = np.median,
    resamples: int = DEFAULT_BOOTSTRAP,
    level: float = 0.95,
    seed: Seed = 0,
) -> tuple[float, float]:
    """Percentile interval: the (1 - level)/2 and (1 + level)/2 quantiles of the bootstrap
    distribution, read as order statistics (no interpolation, so +inf stays +inf)."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    stats = np.sort(bootstrap_stats(x, statistic, resamples, seed))
    b = stats.size
    lo = stats[max(0, math.ceil(b * (1.0 - level) / 2.0) - 1)]
    hi = stats[min(b - 1, math.ceil(b * (1.0 + level) / 2.0) - 1)]
    return float(lo), float(hi)


def bootstrap_mean(
    x: Sequence[float] | np.ndarray, rng: np.random.Generator, resamples: int = DEFAULT_BOOTSTRAP
) -> tuple[float, float, float]:
    """(mean, lo, hi): the 95% bootstrap interval of the mean drawn from the caller's
    stream (an experiment draws it from its one seeded Generator); nan when x is empty."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return (math.nan, math.nan, math.nan)
    lo, hi = bootstrap_ci(a, statistic=np.mean, resamples=resamples, seed=rng)
    return (float(a.mean()), lo, hi)
