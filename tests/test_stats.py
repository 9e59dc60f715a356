"""The one owner of the package's intervals and quantiles, against published values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qubot_fleet.stats import (
    bootstrap_ci,
    bootstrap_mean,
    bootstrap_stats,
    clopper_pearson,
    normal_quantile,
    t_halfwidth,
    t_quantile,
    wilson,
)


@pytest.mark.parametrize(
    ("dof", "t975"),
    # Student's t, 0.975 quantile, from the published table (Fisher & Yates; NIST e-Handbook 1.3.6.7.2)
    [
        (1, 12.706),
        (2, 4.303),
        (5, 2.571),
        (10, 2.228),
        (11, 2.201),
        (15, 2.131),
        (20, 2.086),
        (30, 2.042),
        (120, 1.980),
    ],
)
def test_t_quantile_matches_the_published_table(dof: int, t975: float) -> None:
    assert t_quantile(0.975, dof) == pytest.approx(t975, abs=5e-4)  # the table's rounding


def test_t_quantile_is_symmetric_and_tends_to_the_normal() -> None:
    assert t_quantile(0.025, 7) == pytest.approx(-t_quantile(0.975, 7), rel=1e-9)
    assert t_quantile(0.5, 3) == 0.0
    assert t_quantile(0.975, 1e7) == pytest.approx(normal_quantile(0.975), abs=1e-5)
    assert normal_quantile(0.975) == pytest.approx(1.959963984540054, abs=1e-9)
    with pytest.raises(ValueError):
        t_quantile(1.0, 3)


def test_t_halfwidth_is_the_textbook_interval() -> None:
    x = [1.0, 2.0, 3.0, 4.0]  # sd = sqrt(5/3), t(0.975, 3) = 3.182
    assert t_halfwidth(x) == pytest.approx(3.182 * math.sqrt(5 / 3) / 2, abs=1e-3)
    assert math.isnan(t_halfwidth([1.0]))


def test_wilson_edges_follow_the_one_rule() -> None:
    assert wilson(0, 0) == (0.0, 1.0)  # no trials: nothing known
    lo, hi = wilson(200, 200)
    assert 0.98 < lo < 1.0 and hi == 1.0
    lo, hi = wilson(0, 7)
    assert lo == 0.0 and 0.0 < hi < 1.0
    for k in range(0, 31):
        lo, hi = wilson(k, 30)
        assert 0.0 <= lo <= k / 30 <= hi <= 1.0
    lo, hi = wilson(50, 100)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(2 * 1.96 * 0.05, rel=0.03)
    assert wilson(5, 10, level=0.99)[0] < wilson(5, 10)[0]
    with pytest.raises(ValueError):
        wilson(3, 2)


def test_clopper_pearson_is_wider_than_wilson_and_exact_at_the_edges() -> None:
    assert clopper_pearson(0, 10)[1] == pytest.approx(1 - 0.025 ** (1 / 10), abs=1e-9)  # closed form at k = 0
    assert clopper_pearson(10, 10)[0] == pytest.approx(0.025 ** (1 / 10), abs=1e-9)
    for k in (1, 5, 9):
        w, c = wilson(k, 10), clopper_pearson(k, 10)
        assert c[0] < w[0] and w[1] < c[1]


def test_bootstrap_is_the_percentile_interval_by_order_statistics() -> None:
    x = np.arange(20.0)
    lo, hi = bootstrap_ci(x, statistic=np.mean, resamples=400, seed=3)
    assert lo < x.mean() < hi
    draws = bootstrap_stats(x, np.mean, resamples=400, seed=3)
    assert lo in draws and hi in draws  # order statistics, never an interpolation between two
    censored = [1.0, 2.0, math.inf, math.inf, math.inf]
    assert bootstrap_ci(censored, resamples=200)[1] == math.inf  # +inf survives, no nan
    mean, mlo, mhi = bootstrap_mean(x, np.random.default_rng(3), resamples=400)
    assert (mlo, mhi) == (lo, hi) and mean == x.mean()  # the same rule from the caller's stream
    assert all(math.isnan(v) for v in bootstrap_mean([], np.random.default_rng(0)))
