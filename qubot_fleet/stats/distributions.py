"""The normal and Student's t distributions, and the regularised incomplete beta they
(and Clopper-Pearson) rest on, from the standard library alone.

Why written out: numpy has no distributions and scipy is not a runtime dependency, yet
the survey's threshold, every t-interval and the exact binomial interval need exact
quantiles. A table with an extrapolation beyond it would differ from the textbook by a
few percent past its last row; these differ by less than 1e-9.
"""

from __future__ import annotations

import math

__all__ = [
    "beta_quantile",
    "betainc",
    "normal_quantile",
    "normal_sf",
    "student_t_isf",
    "student_t_sf",
    "t_quantile",
]


def normal_sf(z: float) -> float:
    """P(Z > z) for a standard normal Z."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def normal_quantile(q: float) -> float:
    """z with P(Z <= z) = q, by bisection on erfc (exact to ~1e-12; called rarely)."""
    if not 0.0 < q < 1.0:
        raise ValueError(f"q must be in (0, 1), got {q!r}")
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 1.0 - normal_sf(mid) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 1e-15:
            break
    return h


def betainc(a: float, b: float, x: float) -> float:
    """Regularised incomplete beta I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    lbt = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(lbt) * _betacf(a, b, x) / a
    return 1.0 - math.exp(lbt) * _betacf(b, a, 1.0 - x) / b


def beta_quantile(q: float, a: float, b: float) -> float:
    """x with I_x(a, b) = q, by bisection (100 halvings: below 1e-30 of the unit interval)."""
    lo, hi = 0.0, 1.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if betainc(a, b, mid) < q:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def student_t_sf(t: float, nu: float) -> float:
    """P(T > t) for Student's t with ``nu`` degrees of freedom."""
    if nu <= 0:
        raise ValueError(f"nu must be > 0, got {nu!r}")
    if t < 0:
        return 1.0 - student_t_sf(-t, nu)
    return 0.5 * betainc(0.5 * nu, 0.5, nu / (nu + t * t))


def student_t_isf(p: float, nu: float) -> float:
    """The t with P(T > t) = p (0 < p <= 1/2), by bisection on log p (so a survey's
    per-reading tail of 1e-9 is found as precisely as a 2.5% one)."""
    if not 0.0 < p <= 0.5:
        raise ValueError(f"p must be in (0, 1/2], got {p!r}")
    lo, hi = 0.0, 1.0
    while student_t_sf(hi, nu) > p:
        hi *= 2.0
        if hi > 1e12:
            return math.inf
    target = math.log(p)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if math.log(max(student_t_sf(mid, nu), 1e-320)) > target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10 * hi:
            break
    return 0.5 * (lo + hi)


def t_quantile(q: float, nu: float) -> float:
    """t with P(T <= t) = q for Student's t with ``nu`` degrees of freedom (0.975 gives
    the factor of a two-sided 95% interval)."""
    if not 0.0 < q < 1.0:
        raise ValueError(f"q must be in (0, 1), got {q!r}")
    if q == 0.5:
        return 0.0
    return student_t_isf(1.0 - q, nu) if q > 0.5 else -student_t_isf(q, nu)
