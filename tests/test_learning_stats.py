"""The study's statistics against hand-computed and published values (no scipy needed),
and against scipy only when scipy happens to be importable."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from qubot_fleet.stats import (
    bootstrap_ci,
    bootstrap_stats,
    fisher_exact,
    holm,
    mann_whitney_u,
    wilson,
)


def test_fisher_against_published_and_hand_values() -> None:
    # Fisher's lady tasting tea, 3 of 4 right: two-sided p = 34/70 (Fisher 1935; R's fisher.test)
    assert fisher_exact(3, 1, 1, 3) == pytest.approx(34 / 70, rel=1e-12)
    # 18/20 against 20/20: only the two tables with both failures in one group are as
    # unlikely, C(38,18)/C(40,20) each = 20*19/(40*39): p = 2 * 380/1560 = 19/39
    assert fisher_exact(18, 2, 20, 0) == pytest.approx(19 / 39, rel=1e-12)
    # 19/20 against 20/20: every table is at least as likely as... the observed one is the likeliest
    assert fisher_exact(19, 1, 20, 0) == pytest.approx(1.0)
    # 9/20 against 20/20: 2 C(20,11) / C(40,11) = 335920 / 2311801440
    assert fisher_exact(9, 11, 20, 0) == pytest.approx(335920 / 2311801440, rel=1e-10)
    assert fisher_exact(0, 0, 5, 5) == 1.0 and fisher_exact(20, 0, 20, 0) == 1.0
    assert fisher_exact(5, 2, 3, 7) == pytest.approx(fisher_exact(7, 3, 2, 5), rel=1e-12)  # symmetric
    with pytest.raises(ValueError):
        fisher_exact(-1, 2, 3, 4)


def test_mann_whitney_small_exact_and_normal() -> None:
    # complete separation, 3 and 3: U = 0, P = 2 / C(6,3) (the smallest entry of the U table)
    assert mann_whitney_u([1, 2, 3], [4, 5, 6]) == (0.0, pytest.approx(2 / 20))
    assert mann_whitney_u([1, 2], [3, 4, 5]) == (0.0, pytest.approx(2 / 10))
    # n = 20 each, no ties: evens against odds of 0..39, by hand:
    # R1 = sum(2k + 1, k < 20) = 400, U = 400 - 210 = 190, mu = 200, var = 400 * 41 / 12,
    # z = (10 - 0.5) / sqrt(var)
    u, p = mann_whitney_u(np.arange(0, 40, 2), np.arange(1, 40, 2))
    z = 9.5 / math.sqrt(400 * 41 / 12)
    assert u == 190.0 and p == pytest.approx(math.erfc(z / math.sqrt(2)), rel=1e-12)
    assert p == pytest.approx(0.7971974, abs=1e-6)
    # everything tied (e.g. both all censored): no evidence
    assert mann_whitney_u([np.inf] * 20, [np.inf] * 20)[1] == 1.0
    assert mann_whitney_u([1.0] * 3, [1.0] * 4)[1] == 1.0


def test_mann_whitney_exact_with_ties_is_the_permutation_distribution() -> None:
    x = [1.0, 2, 2, 3, np.inf]
    y = [2.0, 3, 3, 4, np.inf, np.inf, 5]
    u, p = mann_whitney_u(x, y)
    pooled = np.array(x + y)
    stats = []
    for pick in itertools.combinations(range(pooled.size), len(x)):
        mask = np.zeros(pooled.size, dtype=bool)
        mask[list(pick)] = True
        a, b = pooled[mask], pooled[~mask]
        stats.append(sum((ai > bj) + 0.5 * (ai == bj) for ai in a for bj in b))
    stats = np.array(stats)
    brute = min(1.0, 2 * min((stats <= u + 1e-9).mean(), (stats >= u - 1e-9).mean()))
    assert p == pytest.approx(brute, rel=1e-12)
    assert u == sum((xi > yj) + 0.5 * (xi == yj) for xi in x for yj in y)


def test_holm_by_hand() -> None:
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06, 0.04 -> monotone 0.06
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert holm([]) == []


def test_wilson_by_formula() -> None:
    z = 1.959963984540054
    assert wilson(20, 20) == pytest.approx((20 / (20 + z * z), 1.0), rel=1e-9)
    assert wilson(0, 20) == pytest.approx((0.0, 1 - 20 / (20 + z * z)), rel=1e-9)
    lo, hi = wilson(10, 20)
    assert lo == pytest.approx(1 - hi) and lo == pytest.approx(0.2992980, abs=1e-6)


def test_bootstrap_by_hand_and_its_seed() -> None:
    # resamples of [0, 1]: median 0, 0.5, 1 with probabilities 1/4, 1/2, 1/4
    stats = bootstrap_stats([0.0, 1.0], resamples=4000, seed=3)
    n = stats.size
    for value, prob in ((0.0, 0.25), (0.5, 0.5), (1.0, 0.25)):
        k = int((stats == value).sum())
        assert abs(k - n * prob) <= 5 * math.sqrt(n * prob * (1 - prob))  # 5 sd
    assert bootstrap_ci([0.0, 1.0]) == (0.0, 1.0)
    assert bootstrap_ci([3.0, 3.0, 3.0]) == (3.0, 3.0)
    assert bootstrap_ci([5.0, 1, 7, 2], seed=1) == bootstrap_ci([5.0, 1, 7, 2], seed=1)
    # censored values stay +inf: more than half censored -> the upper end is not reached
    lo, hi = bootstrap_ci([1.0, 2.0, np.inf, np.inf, np.inf])
    assert lo == 1.0 and hi == np.inf


def test_bootstrap_interval_covers_the_median_about_95_percent() -> None:
    rng = np.random.default_rng(11)
    runs, hits = 200, 0
    for i in range(runs):
        lo, hi = bootstrap_ci(rng.exponential(1.0, 40), resamples=500, seed=i)
        hits += lo <= math.log(2) <= hi
    # percentile intervals of a median run a little wide or narrow; a 95% nominal
    # interval covering fewer than 85% or all 200 would be a bug (binomial sd ~ 3%)
    assert 0.85 * runs <= hits <= runs - 1


def test_against_scipy_when_available() -> None:
    st = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(5)
    for _ in range(30):
        a, b, c, d = (int(v) for v in rng.integers(0, 21, 4))
        assert fisher_exact(a, b, c, d) == pytest.approx(st.fisher_exact([[a, b], [c, d]])[1], rel=1e-9, abs=1e-12)
        x = rng.integers(0, 8, 20).astype(float)
        y = rng.integers(2, 10, 25).astype(float)
        x[rng.random(20) < 0.2] = np.inf
        ref = st.mannwhitneyu(x, y, method="asymptotic", use_continuity=True)
        assert mann_whitney_u(x, y) == (ref.statistic, pytest.approx(ref.pvalue, rel=1e-9))
        perm = rng.permutation(12).astype(float)  # no ties: scipy's exact table applies
        xs, ys = perm[:5], perm[5:]
        assert mann_whitney_u(xs, ys)[1] == pytest.approx(st.mannwhitneyu(xs, ys, method="exact").pvalue, rel=1e-9)
