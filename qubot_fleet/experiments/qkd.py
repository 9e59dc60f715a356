"""The QKD experiments: secret key rate against QBER and block size, Cascade's leak, fleet runs.

Why two ways of running BB84:

- `key_rate_sweep` runs the classical post-processing of one sifted block in process,
  through the same functions the executors call (the sample split and `finite_key`'s
  bound, `cascade`, `auth`'s verification tags), on a binary symmetric channel with
  crossover Q (what qnet's depolarizing channel p does to sifted bits, Q = p / 2).  That
  reaches the block sizes the bound is about (10^3 to 10^6 sifted bits) in seconds.
- `run_qkd` runs real `qkd` tasks between two qubot processes over a real qnet (a
  throw-away mesh, `ops.lab`), as the fleet does, at the sizes a mesh carries quickly.

The rate is per sifted bit, l / N with N = n + k, as in Tomamichel et al.'s Fig. 2; the
net rate subtracts the 192 bits a session spends on authentication (keys.AUTH_BITS).
Q_tol is fixed before each block is drawn, as the task fixes it (`tolerance_for`: the
channel's QBER plus 2.33 standard deviations of the sample's, so about 1% of blocks
abort).  The bounds drawn beside the measurements: Eq. (2) with leak_EC = f n h(Q) (f = 1,
one-way error correction at the Shannon limit, and f = cascade.LEAK_EFFICIENCY, Cascade's
parities and Bob's comparisons), and the asymptotic rate 1 - 2 h(Q) (the paper's r_max:
k/N -> 0, error correction at the Shannon limit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from qubot_fleet.progress import Progress
from qubot_fleet.robot.tasks.qkd import auth, cascade, finite_key
from qubot_fleet.robot.tasks.qkd.alice import SAMPLE_FRACTION, SCHEDULE
from qubot_fleet.robot.tasks.qkd.keys import AUTH_BITS
from qubot_fleet.stats import t_halfwidth
from qubot_fleet.tasks.params import QkdParams

__all__ = [
    "CASCADE_HEADERS",
    "EPSILON_COR",
    "EPSILON_SEC",
    "RATE_HEADERS",
    "RATE_NOTE",
    "CascadeRow",
    "RatePoint",
    "asymptotic_rate",
    "bound_rate",
    "cascade_rows",
    "cascade_table",
    "key_rate_sweep",
    "one_block",
    "plot_rates",
    "rate_rows",
    "tolerance_for",
]

# the task's own defaults (the qkd params model owns them), so the sweep models what a task does
EPSILON_SEC: float = QkdParams.model_fields["epsilon_sec"].default
EPSILON_COR: float = QkdParams.model_fields["epsilon_cor"].default


def asymptotic_rate(qber: float) -> float:
    """1 - 2 h(Q): the key per sifted bit as N -> infinity (Tomamichel et al., r_max)."""
    return max(0.0, 1.0 - 2.0 * finite_key.binary_entropy(qber))


def tolerance_for(qber: float, k: int) -> float:
    """Q_tol fixed before a block: the channel's QBER plus 2.33 sd of a k-bit sample's
    (normal approximation: about 1% of blocks see more and abort), at least 1/k."""
    return qber + max(2.33 * math.sqrt(qber * (1 - qber) / k), 1.0 / k)


def bound_rate(qber: float, sifted: int, efficiency: float, eps_sec: float, eps_cor: float) -> float:
    """Eq. (2) per sifted bit for this protocol's split at Q_tol = tolerance_for(qber, k),
    leak_EC = efficiency n h(Q) + tag bits."""
    k = finite_key.sample_size(sifted, SAMPLE_FRACTION)
    n = sifted - k
    leak = int(math.ceil(efficiency * n * finite_key.binary_entropy(qber))) + auth.verification_tag_bits(n, eps_cor)
    return finite_key.key_length(n, k, tolerance_for(qber, k), leak, eps_sec, eps_cor).length / sifted


def one_block(
    qber: float, sifted: int, seed: int, eps_sec: float = EPSILON_SEC, eps_cor: float = EPSILON_COR
) -> dict[str, Any]:
    """One sifted block through sampling, the tolerance test, Cascade, verification and Eq. (2)."""
    rng = np.random.default_rng([seed, sifted, int(round(qber * 1e6))])
    alice = rng.integers(2, size=sifted)
    bob = alice ^ (rng.random(sifted) < qber)
    k = finite_key.sample_size(sifted, SAMPLE_FRACTION)
    sample = np.zeros(sifted, dtype=bool)
    sample[rng.choice(sifted, size=k, replace=False)] = True
    lam = float(np.mean(alice[sample] != bob[sample]))
    tol = tolerance_for(qber, k)  # fixed before the sample was seen
    a_key, b_key = alice[~sample], bob[~sample]
    n = a_key.size
    sizes = cascade.block_sizes(max(lam, 1.0 / k), n, SCHEDULE)
    rec = cascade.reconcile(a_key, b_key, int(rng.integers(2**62)), sizes)
    tag_bits = auth.verification_tag_bits(n, eps_cor)
    bound = finite_key.key_length(n, k, tol, cascade.leak_ec(rec.leaked) + tag_bits, eps_sec, eps_cor)
    # the tags compare the keys; a leftover error (probability ~ the frame error) aborts
    length = bound.length if rec.errors_left == 0 and lam <= tol else 0
    return {
        "qber": qber,
        "sifted": sifted,
        "seed": seed,
        "sample_qber": lam,
        "qber_tolerance": tol,
        "aborted": lam > tol,
        "leaked": rec.leaked,
        "efficiency": rec.efficiency(),
        "rounds": rec.rounds,
        "errors_left": rec.errors_left,
        "length": length,
        "rate": length / sifted,
        "net_rate": (length - AUTH_BITS) / sifted,
        "mu": bound.mu,
    }


@dataclass(frozen=True)
class RatePoint:
    """One (QBER, block) point over seeds, with the bounds at that point."""

    qber: float
    sifted: int
    seeds: int
    rate_mean: float
    rate_ci95: float  # half-width of the t interval of the mean
    rate_min: float
    rate_max: float
    net_rate_mean: float
    efficiency_mean: float
    keys: int  # seeds that left a key
    bound_shannon: float  # Eq. (2) with f = 1
    bound_cascade: float  # Eq. (2) with f = cascade.LEAK_EFFICIENCY
    asymptotic: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def key_rate_sweep(
    qbers: Sequence[float],
    sizes: Sequence[int],
    seeds: int,
    eps_sec: float = EPSILON_SEC,
    eps_cor: float = EPSILON_COR,
    progress: Progress | None = None,
) -> list[RatePoint]:
    """Every (QBER, sifted block) pair, `seeds` blocks each."""
    points = []
    total, done = len(qbers) * len(sizes), 0
    for q in qbers:
        for size in sizes:
            runs = [one_block(q, size, s, eps_sec, eps_cor) for s in range(seeds)]
            rates = np.array([r["rate"] for r in runs])
            effs = [r["efficiency"] for r in runs if math.isfinite(r["efficiency"])]
            half = t_halfwidth(rates) if seeds > 1 else 0.0
            points.append(
                RatePoint(
                    qber=q,
                    sifted=size,
                    seeds=seeds,
                    rate_mean=float(rates.mean()),
                    rate_ci95=half,
                    rate_min=float(rates.min()),
                    rate_max=float(rates.max()),
                    net_rate_mean=float(np.mean([r["net_rate"] for r in runs])),
                    efficiency_mean=float(np.mean(effs)) if effs else math.nan,
                    keys=sum(r["length"] > 0 for r in runs),
                    bound_shannon=bound_rate(q, size, 1.0, eps_sec, eps_cor),
                    bound_cascade=bound_rate(q, size, cascade.LEAK_EFFICIENCY, eps_sec, eps_cor),
                    asymptotic=asymptotic_rate(q),
                )
            )
            done += 1
            if progress is not None:
                progress(done, total)
    return points


@dataclass(frozen=True)
class CascadeRow:
    schedule: str
    qber: float
    n: int
    seeds: int
    efficiency_mean: float
    efficiency_min: float
    efficiency_max: float
    rounds_max: int
    errors_left: int


def cascade_table(
    qbers: Sequence[float], sizes: Sequence[int], seeds: int, schedules: Sequence[str] = cascade.SCHEDULES
) -> list[CascadeRow]:
    """leak / (n h(e)) of Cascade on fixed seeds, e the block's actual error fraction."""
    rows = []
    for schedule in schedules:
        for q in qbers:
            for n in sizes:
                effs, rounds, left = [], [], 0
                for seed in range(seeds):
                    rng = np.random.default_rng([seed, n, int(round(q * 1e6))])
                    alice = rng.integers(2, size=n)
                    rec = cascade.reconcile(
                        alice, alice ^ (rng.random(n) < q), seed, cascade.block_sizes(q, n, schedule)
                    )
                    effs.append(rec.efficiency())
                    rounds.append(rec.rounds)
                    left += rec.errors_left
                rows.append(
                    CascadeRow(schedule, q, n, seeds, float(np.mean(effs)), min(effs), max(effs), max(rounds), left)
                )
    return rows


def plot_rates(
    path: str,
    by_qber: list[RatePoint],
    by_size: list[RatePoint],
    eps_sec: float = EPSILON_SEC,
    eps_cor: float = EPSILON_COR,
) -> None:
    """Two panels: rate against QBER at fixed blocks, rate against block size at fixed QBERs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    grid = np.linspace(0.0, 0.12, 121)
    ax1.plot(grid, [asymptotic_rate(q) for q in grid], "k--", lw=1, label="asymptotic 1 - 2h(Q)")
    for i, size in enumerate(sorted({p.sifted for p in by_qber})):
        pts = [p for p in by_qber if p.sifted == size]
        color = f"C{i}"
        fine = np.linspace(0.0, max(p.qber for p in pts) * 1.2, 80)
        ax1.plot(fine, [bound_rate(q, size, 1.0, eps_sec, eps_cor) for q in fine], "-", color=color, lw=0.8)
        ax1.plot(fine, [bound_rate(q, size, cascade.LEAK_EFFICIENCY, eps_sec, eps_cor) for q in fine], ":", color=color)
        ax1.errorbar(
            [p.qber for p in pts],
            [p.rate_mean for p in pts],
            yerr=[p.rate_ci95 for p in pts],
            fmt="o",
            color=color,
            ms=4,
            label=f"measured, N = {size}",
        )
    ax1.set_xlabel("QBER Q")
    ax1.set_ylabel("secret key rate l / N (per sifted bit)")
    ax1.set_title(f"against QBER (lines: Eq. 2 with f = 1 solid, f = {cascade.LEAK_EFFICIENCY:g} dotted)", fontsize=9)
    ax1.set_ylim(bottom=0)
    ax1.legend(fontsize=8)
    for i, q in enumerate(sorted({p.qber for p in by_size})):
        pts = sorted((p for p in by_size if p.qber == q), key=lambda p: p.sifted)
        color = f"C{i}"
        fine = np.geomspace(min(p.sifted for p in pts), max(p.sifted for p in pts), 60).astype(int)
        ax2.plot(fine, [bound_rate(q, int(s), 1.0, eps_sec, eps_cor) for s in fine], "-", color=color, lw=0.8)
        ax2.plot(
            fine, [bound_rate(q, int(s), cascade.LEAK_EFFICIENCY, eps_sec, eps_cor) for s in fine], ":", color=color
        )
        ax2.axhline(asymptotic_rate(q), color=color, ls="--", lw=0.8)
        ax2.errorbar(
            [p.sifted for p in pts],
            [p.rate_mean for p in pts],
            yerr=[p.rate_ci95 for p in pts],
            fmt="o",
            color=color,
            ms=4,
            label=f"measured, Q = {q:g}",
        )
    ax2.set_xscale("log")
    ax2.set_xlabel("sifted block N = n + k")
    ax2.set_ylabel("secret key rate l / N")
    ax2.set_title(
        f"against block size (Eq. 2: f = 1 solid, f = {cascade.LEAK_EFFICIENCY:g} dotted; dashed: 1 - 2h(Q))",
        fontsize=9,
    )
    ax2.set_ylim(bottom=0)
    ax2.legend(fontsize=8)
    fig.suptitle(
        f"BB84, finite-key (Tomamichel et al. 2012), eps_sec {eps_sec:g}, eps_cor {eps_cor:g}, 25% sample, Cascade",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# -- what the command prints (through cli.ui) ------------------------------------------

RATE_HEADERS = (
    *("Q", "N", "l/N", "+-95%", "min", "max", "keys", "net", "f", "Eq2 f=1"),
    *(f"Eq2 f={cascade.LEAK_EFFICIENCY:g}", "1-2h(Q)"),
)
CASCADE_HEADERS = ("schedule", "Q", "n", "f mean", "f min", "f max", "round trips", "errors left")
RATE_NOTE = (
    "l/N per sifted bit, mean and 95% t interval over seeds; net: after the 192 bits a session spends on "
    "authentication; f: Alice's Cascade parities / (n h(e)), Bob's comparisons leak as many again; Eq2: the "
    "finite-key bound at Q_tol fixed in advance (Q + 2.33 sd) with leak_EC = f n h(Q)"
)


def rate_rows(points: list[RatePoint]) -> list[list[str]]:
    return [
        [
            f"{p.qber:.3f}",
            str(p.sifted),
            f"{p.rate_mean:.4f}",
            f"{p.rate_ci95:.4f}",
            f"{p.rate_min:.4f}",
            f"{p.rate_max:.4f}",
            f"{p.keys}/{p.seeds}",
            f"{p.net_rate_mean:.4f}",
            f"{p.efficiency_mean:.3f}",
            f"{p.bound_shannon:.4f}",
            f"{p.bound_cascade:.4f}",
            f"{p.asymptotic:.4f}",
        ]
        for p in points
    ]


def cascade_rows(rows: list[CascadeRow]) -> list[list[str]]:
    return [
        [
            r.schedule,
            f"{r.qber:.2f}",
            str(r.n),
            f"{r.efficiency_mean:.3f}",
            f"{r.efficiency_min:.3f}",
            f"{r.efficiency_max:.3f}",
            str(r.rounds_max),
            str(r.errors_left),
        ]
        for r in rows
    ]
