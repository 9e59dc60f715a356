"""The survey's background, learned from its own readings: a sigma-clipped regression.

Why a fit over the survey and not a gradiometer: each qubot carries one SquidSensor and
one QuantumWellHallSensor (the paper's Fig. 1), not matched pairs, and a single
sensor's reading holds three things the qubot does not know in advance: the site's
field (Earth field plus a regional gradient, smooth over tens of metres), the sensor's
own offset and its slow drift (1/f noise, the Hall sensor's temperature), and the
anomaly.  The first two are smooth in space and in time; an anomaly is compact (a
dipole's field falls as 1/r^3).  So the background is modelled as

    B_bg(x, y, t) = b0 + gx x + gy y + d1 tau + d2 tau^2,     tau = time scaled to [-1, 1],

a plane in space (the site) plus a quadratic in time (the sensor's drift), fitted by
least squares with iterative 3-sigma clipping: fit, estimate the scale from the median
absolute deviation, drop readings beyond 3 sigma, refit, until the kept set stops
changing.  Clipping gives a strong anomaly no weight at all (Huber weights would still
give it a little, a bias growing with its strength).  The plane is what 1-20 nT/m site
gradients need over a survey of ~10 m; a real site with geology would need more terms.

The uncertainty goes into the test.  Each reading's residual is standardised by what
it would be if the reading were noise: sigma sqrt(1 - h) for a kept reading, sigma
sqrt(1 + h) for a clipped one (h its leverage: the variance of the fitted background
at that reading over sigma^2), and sigma itself is estimated from nu = n_kept - rank
residuals (corrected for the clipping's truncation), so the standardised residual is
Student-t with nu degrees of freedom under the no-anomaly hypothesis, not normal.  The
threshold for a whole-survey false-alarm probability P_fa over n readings is the t
quantile at the per-reading two-sided level 1 - (1 - P_fa)^(1/n) (Sidak).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qubot_fleet.stats import student_t_isf

__all__ = [
    "CLIP_SIGMA",
    "MIN_DOF",
    "BackgroundFit",
    "fit_background",
    "threshold_sigma",
]

CLIP_SIGMA = 3.0
MIN_DOF = 3  # fewer residuals than this and a term is dropped (tau^2, tau, then the plane)
_MAD_TO_SIGMA = 1.482602218505602  # 1 / Phi^-1(3/4)
TERMS = ("b0", "gx", "gy", "d1", "d2")


@dataclass(frozen=True)
class BackgroundFit:
    """The learned background at every reading and each reading's standardised residual."""

    terms: tuple[str, ...]  # model terms used (rank-deficient ones are still listed)
    coef: tuple[float, ...]  # per term: T, T/m, T/m, T, T
    sigma_t: float  # estimated noise of one reading (T)
    dof: int  # nu: kept readings - rank
    kept: np.ndarray  # bool per reading: used in the final fit
    background_t: np.ndarray  # the fitted background at each reading (T)
    background_sd_t: np.ndarray  # its standard error at each reading (T)
    z: np.ndarray  # standardised residual per reading (Student-t, nu dof, under no anomaly)
    iterations: int

    def summary(self) -> dict[str, object]:
        return {
            "model": "plane in x, y + quadratic drift in time, 3-sigma clipped least squares",
            "terms": dict(zip(self.terms, self.coef)),
            "sigma_t": self.sigma_t,
            "dof": self.dof,
            "clipped": int((~self.kept).sum()),
            "iterations": self.iterations,
        }


def _truncation_sd(c: float) -> float:
    """sd of a standard normal truncated to [-c, c]: what clipping leaves of sigma."""
    phi = math.exp(-0.5 * c * c) / math.sqrt(2 * math.pi)
    mass = math.erf(c / math.sqrt(2))
    return math.sqrt(1.0 - 2.0 * c * phi / mass)


def _scaled(v: np.ndarray) -> np.ndarray:
    span = float(v.max() - v.min())
    return np.zeros_like(v) if span <= 0 else (v - 0.5 * (v.max() + v.min())) / (0.5 * span)


def _design(xy_m: np.ndarray, t_s: np.ndarray, n_terms: int) -> np.ndarray:
    tau = _scaled(t_s)
    cols = [np.ones_like(t_s), xy_m[:, 0] - xy_m[:, 0].mean(), xy_m[:, 1] - xy_m[:, 1].mean(), tau, tau * tau]
    return np.stack(cols[:n_terms], axis=1)


def _solve(x: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Least squares by SVD: (coef, pseudo-inverse factor W with h = |W^T x|^2, rank)."""
    u, s, vt = np.linalg.svd(x, full_matrices=False)
    tol = s.max() * max(x.shape) * 1e-12 if s.size else 0.0
    good = s > tol
    w = vt[good].T / s[good]  # (p, r): (X^T X)^+ = W W^T
    coef = w @ (u[:, good].T @ b)
    return coef, w, int(good.sum())


def fit_background(
    xy_m: np.ndarray, t_s: np.ndarray, b_t: np.ndarray, clip_sigma: float = CLIP_SIGMA, max_iter: int = 30
) -> BackgroundFit:
    """Fit the survey's background to readings ``b_t`` at positions ``xy_m`` (n, 2), times ``t_s``."""
    xy = np.asarray(xy_m, dtype=float).reshape(-1, 2)
    t = np.asarray(t_s, dtype=float).reshape(-1)
    b = np.asarray(b_t, dtype=float).reshape(-1)
    n = b.size
    if not (xy.shape[0] == t.size == n) or not (np.all(np.isfinite(xy)) and np.all(np.isfinite(t))):
        raise ValueError("fit_background needs finite positions and times, one per reading")
    if not np.all(np.isfinite(b)):
        raise ValueError("fit_background needs finite readings")
    if n < 1 + MIN_DOF:
        raise ValueError(f"the background needs at least {1 + MIN_DOF} readings, got {n}")
    n_terms = len(TERMS)
    while n_terms > 1 and n - n_terms < MIN_DOF + 2:  # leave room for clipping
        n_terms -= 1 if n_terms != 3 else 2  # tau^2, tau, then both plane terms
    x = _design(xy, t, n_terms)
    kept = np.ones(n, dtype=bool)
    iterations = 0
    # 1: robust start, the scale from the median absolute deviation (gross outliers out)
    while iterations < max_iter:
        iterations += 1
        coef, w, rank = _solve(x[kept], b[kept])
        r = b - x @ coef
        rk = r[kept]
        scale = _MAD_TO_SIGMA * float(np.median(np.abs(rk - np.median(rk))))
        if scale <= 0:  # more than half the kept residuals identical (noise-free input)
            scale = float(np.sqrt(np.mean(rk**2)))
        new = np.abs(r) <= clip_sigma * scale if scale > 0 else kept
        if new.sum() - rank < MIN_DOF or np.array_equal(new, kept):
            break
        kept = new
    # 2: self-consistent, the cut at clip_sigma of the final (efficient) scale itself, so
    # the truncation correction of sigma is the right one: a cut at a noisier MAD scale
    # biases sigma low in some surveys, and the far tail (the threshold) is very
    # sensitive to that (3% low gives twice the false alarms at 4.7 sigma)
    for more in range(1, max_iter + 1):
        coef, w, rank = _solve(x[kept], b[kept])
        r = b - x @ coef
        dof = int(kept.sum()) - rank
        sigma = math.sqrt(float(np.sum(r[kept] ** 2)) / dof) / _truncation_sd(clip_sigma)
        h = np.sum((x @ w) ** 2, axis=1)  # leverage of every reading w.r.t. the kept ones
        var_factor = np.where(kept, np.clip(1.0 - h, 1e-12, None), 1.0 + h)
        z = r / (sigma * np.sqrt(var_factor)) if sigma > 0 else np.zeros(n)
        new = np.abs(r) <= clip_sigma * sigma if sigma > 0 else kept
        if new.sum() - rank < MIN_DOF or np.array_equal(new, kept) or more == max_iter:
            break
        kept = new
    iterations += more
    full = np.zeros(len(TERMS))
    full[:n_terms] = coef
    return BackgroundFit(
        terms=TERMS[:n_terms],
        coef=tuple(float(c) for c in full[:n_terms]),
        sigma_t=sigma,
        dof=dof,
        kept=kept,
        background_t=x @ coef,
        background_sd_t=sigma * np.sqrt(h),
        z=z,
        iterations=iterations,
    )


def threshold_sigma(false_alarm: float, readings: int, dof: int) -> float:
    """|z| threshold giving a whole-survey false-alarm probability ``false_alarm`` (Sidak)."""
    if not 0.0 < false_alarm < 1.0:
        raise ValueError(f"false_alarm must be in (0, 1), got {false_alarm!r}")
    if readings < 1 or dof < 1:
        raise ValueError(f"need readings >= 1 and dof >= 1, got {readings}, {dof}")
    per_reading = -math.expm1(math.log1p(-false_alarm) / readings)  # 1 - (1 - P_fa)^(1/n)
    return student_t_isf(0.5 * per_reading, dof)
