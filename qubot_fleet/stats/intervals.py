"""Confidence intervals: Wilson and Clopper-Pearson for a proportion, Student's t for a
mean. Every interval the package prints comes from here.

Wilson's one edge rule: n = 0 trials is knowing nothing, (0, 1) (an arm of the noise
experiment may make no decisions); otherwise the bounds are clamped to [0, 1] and
always contain k/n (at k = 0 or k = n the rounding of centre - half could otherwise
leave the point estimate a hair outside its own interval).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from qubot_fleet.stats.distributions import beta_quantile, normal_quantile, t_quantile

__all__ = ["clopper_pearson", "t_halfwidth", "wilson"]


def _check_counts(k: int, n: int) -> None:
    if n < 0 or not 0 <= k <= max(n, 0):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")


def wilson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials (Wilson, JASA 22, 209 (1927))."""
    _check_counts(k, n)
    _check_level(level)
    if n == 0:
        return 0.0, 1.0
    z = normal_quantile(0.5 + level / 2.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval (Clopper & Pearson, Biometrika 26, 404 (1934)): at least
    ``level`` coverage at every p, at the price of width; n = 0 gives (0, 1)."""
    _check_counts(k, n)
    _check_level(level)
    if n == 0:
        return 0.0, 1.0
    alpha = 1.0 - level
    lo = 0.0 if k == 0 else beta_quantile(alpha / 2, k, n - k + 1)
    hi = 1.0 if k == n else beta_quantile(1 - alpha / 2, k + 1, n - k)
    return lo, hi


def t_halfwidth(x: Sequence[float] | np.ndarray, level: float = 0.95) -> float:
    """Half-width of the Student-t interval of the mean of x (exact quantile at n - 1
    degrees of freedom); nan for fewer than two values, where no spread is known."""
    _check_level(level)
    a = np.asarray(x, dtype=float)
    if a.size < 2:
        return math.nan
    return float(t_quantile(0.5 + level / 2.0, a.size - 1) * np.std(a, ddof=1) / math.sqrt(a.size))
