"""The study's statistics, numpy and the standard library only (scipy is not a runtime
dependency): bootstrap percentile intervals, Wilson intervals for proportions, Fisher's
exact test, the Mann-Whitney U test and Holm's correction.

Why written out here: the study must run wherever the package runs, and each test is a
few lines that a reader can check against a textbook; the tests compare them with
published and hand-computed values (and with scipy when it happens to be installed).

Censored values: a seed that never converged is counted as +inf (later than every
seed that did); medians and ranks handle inf (ties at the worst rank), so a median that
is inf means "not reached within the horizon".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = [
    "DEFAULT_BOOTSTRAP",
    "bootstrap_ci",
    "bootstrap_mean",
    "bootstrap_stats",
    "fisher_exact",
    "holm",
    "mann_whitney_u",
    "normal_sf",
    "wilson",
    "wilson_interval",
]

DEFAULT_BOOTSTRAP = 2000  # resamples (B) for every interval of the study


def normal_sf(z: float) -> float:
    """P(Z > z) for a standard normal Z."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def _normal_quantile(q: float) -> float:
    """z with P(Z <= z) = q, by bisection on erfc (exact to ~1e-12; called rarely)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 1.0 - normal_sf(mid) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def bootstrap_stats(
    x: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = np.median,
    resamples: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
) -> np.ndarray:
    """The statistic of ``resamples`` resamples (with replacement, same size) of x."""
    data = np.asarray(x, dtype=float)
    if data.size == 0:
        raise ValueError("bootstrap needs at least one value")
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, data.size, size=(int(resamples), data.size))
    if statistic is np.median or statistic is np.mean:  # row by row the same numbers, in one call
        return np.asarray(statistic(data[picks], axis=1), dtype=float)
    return np.array([statistic(data[row]) for row in picks], dtype=float)


def bootstrap_ci(
    x: Sequence[float] | np.ndarray,
    statistic: Callable[[np.ndarray], float] = np.median,
    resamples: int = DEFAULT_BOOTSTRAP,
    level: float = 0.95,
    seed: int = 0,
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


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a proportion k/n."""
    if n <= 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n > 0, got k={k}, n={n}")
    z = _normal_quantile(0.5 + level / 2.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _log_comb(n: int, k: int) -> float:
    return math.lgamma(n + 1) - math.lgamma(k + 1) - math.lgamma(n - k + 1)


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided p of Fisher's exact test for the 2x2 table [[a, b], [c, d]].

    With the margins fixed, a is hypergeometric; p is the total probability of the
    tables no more probable than the observed one (the usual two-sided rule, as in R's
    fisher.test), with a relative tolerance of 1e-7 for ties in probability.
    """
    if min(a, b, c, d) < 0:
        raise ValueError(f"counts must be >= 0, got {[a, b, c, d]}")
    row1, row2, col1 = a + b, c + d, a + c
    n = row1 + row2
    lo, hi = max(0, col1 - row2), min(row1, col1)
    if lo == hi:
        return 1.0
    log_total = _log_comb(n, col1)

    def pmf(x: int) -> float:
        return math.exp(_log_comb(row1, x) + _log_comb(row2, col1 - x) - log_total)

    observed = pmf(a)
    p = sum(q for q in (pmf(x) for x in range(lo, hi + 1)) if q <= observed * (1.0 + 1e-7))
    return min(1.0, p)


def _midranks(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ranks 1..N with ties given their mean rank; also the size of every tie group."""
    order = np.argsort(values, kind="mergesort")
    sorted_v = values[order]
    ranks = np.empty(values.size, dtype=float)
    sizes = []
    i = 0
    while i < sorted_v.size:
        j = i
        while j + 1 < sorted_v.size and sorted_v[j + 1] == sorted_v[i]:
            j += 1
        ranks[order[i : j + 1]] = 0.5 * (i + j) + 1.0
        sizes.append(j - i + 1)
        i = j + 1
    return ranks, np.asarray(sizes, dtype=float)


def _exact_rank_sum_tails(ranks: np.ndarray, n1: int, observed: float) -> tuple[float, float]:
    """P(R1 <= observed), P(R1 >= observed) for the rank sum of n1 of the pooled ranks
    drawn without replacement: every subset counted once (ties as they are)."""
    doubled = np.rint(2.0 * ranks).astype(np.int64)  # midranks are multiples of 1/2
    top = int(doubled.sum())
    ways = np.zeros((n1 + 1, top + 1), dtype=float)  # ways[k, s]: subsets of size k, sum s
    ways[0, 0] = 1.0
    for r in doubled:
        ways[1:, r:] = ways[1:, r:] + ways[:-1, : top + 1 - r]
    counts = ways[n1]
    total = counts.sum()
    obs = int(round(2.0 * observed))
    return float(counts[: obs + 1].sum() / total), float(counts[obs:].sum() / total)


def mann_whitney_u(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """(U of x, two-sided p) of the Mann-Whitney U test.

    U counts the pairs (x_i, y_j) with x_i > y_j, ties as one half.  When both samples
    have at least 20 values: the normal approximation with the tie correction of the
    variance and a continuity correction of 1/2; otherwise the exact permutation
    distribution of the rank sum given the ties, p = 2 min(lower, upper tail), at most 1.
    Samples that are all tied give p = 1.
    """
    xs, ys = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n1, n2 = xs.size, ys.size
    if n1 == 0 or n2 == 0:
        raise ValueError("both samples need at least one value")
    if np.isnan(xs).any() or np.isnan(ys).any():
        raise ValueError("NaN in a sample (use +inf for a censored value)")
    ranks, ties = _midranks(np.concatenate([xs, ys]))
    r1 = float(ranks[:n1].sum())
    u1 = r1 - n1 * (n1 + 1) / 2.0
    n = n1 + n2
    if n1 >= 20 and n2 >= 20:
        mu = n1 * n2 / 2.0
        var = n1 * n2 / 12.0 * ((n + 1) - float((ties**3 - ties).sum()) / (n * (n - 1)))
        if var <= 0.0:
            return u1, 1.0
        z = max(0.0, abs(u1 - mu) - 0.5) / math.sqrt(var)
        return u1, min(1.0, 2.0 * normal_sf(z))
    if len(ties) == 1:
        return u1, 1.0
    lower, upper = _exact_rank_sum_tails(ranks, n1, r1)
    return u1, min(1.0, 2.0 * min(lower, upper))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the input order (reject where adjusted < level)."""
    p = np.asarray(pvalues, dtype=float)
    m = p.size
    if m == 0:
        return []
    order = np.argsort(p, kind="mergesort")
    adjusted = np.empty(m)
    running = 0.0
    for i, j in enumerate(order):
        running = max(running, (m - i) * p[j])
        adjusted[j] = min(1.0, running)
    return adjusted.tolist()


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson interval at a z-score (95% at 1.96) that takes n = 0 as knowing nothing,
    (0, 1): the noise experiment's rates, some of whose arms make no decisions."""
    if n == 0:
        return (0.0, 1.0)
    return wilson_interval(k, n, level=1.0 - 2.0 * normal_sf(z))


def bootstrap_mean(x: Sequence[float], rng: np.random.Generator, resamples: int = 2000) -> tuple[float, float, float]:
    """(mean, lo, hi): percentile bootstrap 95% interval of the mean from the caller's
    stream (the noise experiment draws it from its one seeded Generator); nan when empty."""
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return (math.nan, math.nan, math.nan)
    means = a[rng.integers(0, a.size, size=(resamples, a.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return (float(a.mean()), float(lo), float(hi))
