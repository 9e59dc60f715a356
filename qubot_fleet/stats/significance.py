"""Significance tests for the studies: Fisher's exact test, the Mann-Whitney U test and
Holm's correction, numpy and the standard library only.

Why written out here: the studies must run wherever the package runs (scipy is not a
runtime dependency), and each test is a few lines a reader can check against a
textbook; the tests compare them with published and hand-computed values (and with
scipy when it happens to be installed).

Censored values: a seed that never converged is counted as +inf (later than every seed
that did); ranks handle inf (ties at the worst rank).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from qubot_fleet.stats.distributions import normal_sf

__all__ = ["fisher_exact", "holm", "mann_whitney_u"]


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
