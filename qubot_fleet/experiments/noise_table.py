"""Table 1 under noise: Grover search with depolarizing eps per iteration.

Why a closed form and a simulation: the noisy state after j iterates is
(1-eps)^j |psi_j><psi_j| + (1 - (1-eps)^j) I/D (each depolarizing event leaves a state
that the following iterates keep uniform on average), so the success probability is

    P_j = (1-eps)^j sin^2((2j+1) theta) + (1 - (1-eps)^j) / D,   sin^2 theta = 1/D,

and a qubot that must be sure repeats (j iterates + one classical check) until it finds
the marked action: (j+1)/P_j queries per state, minimised over j.  The trajectories
check the formula instead of assuming it: after each iterate, with probability eps the
register is reset to a uniformly random basis state (an unravelling of I/D), and the
remaining iterates are applied exactly (quantum.grover.amplify, from any start).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from qubot_fleet.quantum.exact import register_size
from qubot_fleet.quantum.grover import amplify, optimal_iterations
from qubot_fleet.stats import wilson

__all__ = [
    "COMPACT_COLUMNS",
    "TABLE_ACTIONS",
    "TABLE_EPS",
    "NoisyRow",
    "best_iterations",
    "noisy_row",
    "noisy_success",
    "sample_success",
]

TABLE_ACTIONS: tuple[int, ...] = tuple(10**k for k in range(2, 9))
TABLE_EPS: tuple[float, ...] = (0.0, 1e-4, 1e-3, 1e-2)
SAMPLED_MAX = 1 << 14  # trajectories up to this register size (dense amplify per attempt)


def noisy_success(dim: int, j: np.ndarray | int, eps: float) -> np.ndarray:
    """P_j for one marked state among ``dim`` under depolarizing eps per iterate."""
    jj = np.asarray(j, dtype=float)
    theta = math.asin(math.sqrt(1.0 / dim))
    keep = (1.0 - eps) ** jj
    return keep * np.sin((2 * jj + 1) * theta) ** 2 + (1.0 - keep) / dim


def best_iterations(dim: int, eps: float) -> tuple[int, float, float]:
    """(j*, P_j*, (j*+1)/P_j*): the iteration count a sure qubot should use."""
    j = np.arange(0, int(1.3 * optimal_iterations(dim, 1)) + 2)
    q = (j + 1) / noisy_success(dim, j, eps)
    k = int(np.argmin(q))
    return int(j[k]), float(noisy_success(dim, j[k], eps)), float(q[k])


def sample_success(dim: int, j: int, eps: float, rng: np.random.Generator) -> bool:
    """One trajectory of j noisy iterates, then a measurement: was the marked state found?"""
    good = int(rng.integers(dim))
    r = j if eps == 0.0 else int(math.floor(math.log(1.0 - rng.random()) / math.log1p(-eps)))
    if r >= j:  # no reset: j iterates from the uniform start
        psi = np.full(dim, 1.0 / math.sqrt(dim))
        after = j
    else:  # the last reset left |x>; r iterates follow
        psi = np.zeros(dim)
        psi[int(rng.integers(dim))] = 1.0
        after = r
    out = amplify(psi, good, after)
    return bool(rng.random() < abs(out[good]) ** 2)


@dataclass(frozen=True)
class NoisyRow:
    actions: int
    qubits: int
    eps: float
    j0: int  # int(pi/(4 theta)): the noise-free count
    j0_eps: float
    p_j0: float
    j_star: int
    p_star: float
    q_star: float  # expected queries per state at j*
    q_noiseless: float
    classical: float  # (N_a + 1)/2
    advantage: float  # classical / q_star
    sampled: int  # trials at j* (0: not sampled)
    sampled_p: float
    sampled_lo: float
    sampled_hi: float
    measured_q: float
    measured_q_se: float

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def noisy_row(n_actions: int, eps: float, trials: int, rng: np.random.Generator) -> NoisyRow:
    """One (N_a, eps) cell: the closed form, and trajectories when the register is small."""
    dim = register_size(n_actions, "qubits")
    j0 = optimal_iterations(dim, 1)
    j_star, p_star, q_star = best_iterations(dim, eps)
    _, _, q0 = best_iterations(dim, 0.0)
    nan = math.nan
    k, p, lo, hi, mq, se, n = 0, nan, nan, nan, nan, nan, 0
    if dim <= SAMPLED_MAX and trials > 0:
        n = trials
        k = sum(sample_success(dim, j_star, eps, rng) for _ in range(trials))
        p, (lo, hi) = k / trials, wilson(k, trials)
        spent = []
        for _ in range(trials):
            attempts = 1
            while not sample_success(dim, j_star, eps, rng) and attempts < 100_000:
                attempts += 1
            spent.append(attempts * (j_star + 1))
        mq, se = float(np.mean(spent)), float(np.std(spent, ddof=1) / math.sqrt(trials))
    classical = (n_actions + 1) / 2
    return NoisyRow(
        int(n_actions),
        dim.bit_length() - 1,
        float(eps),
        j0,
        j0 * eps,
        float(noisy_success(dim, j0, eps)),
        j_star,
        p_star,
        q_star,
        q0,
        classical,
        classical / q_star,
        n,
        p,
        lo,
        hi,
        mq,
        se,
    )


COMPACT_COLUMNS = ("N_a", "eps", "j0", "P(j0)", "j*", "P(j*)", "q*/state", "advantage", "measured q")


def format_table(rows: Sequence[NoisyRow], wide: bool = True) -> tuple[list[str], list[list[str]]]:
    """Table 1 under noise; without `wide` only COMPACT_COLUMNS, to fit 80 columns."""
    head, body = _every_column(rows)
    if wide:
        return head, body
    keep = [head.index(c) for c in COMPACT_COLUMNS]
    return [head[i] for i in keep], [[row[i].split(" +- ")[0] for i in keep] for row in body]


def _every_column(rows: Sequence[NoisyRow]) -> tuple[list[str], list[list[str]]]:
    head = [
        "N_a",
        "qubits",
        "eps",
        "j0",
        "j0*eps",
        "P(j0)",
        "j*",
        "P(j*)",
        "q*/state",
        "noise-free",
        "classical",
        "advantage",
        "sampled P(j*) [95%]",
        "measured q",
    ]
    table = [head]
    for r in rows:
        table.append(
            [
                f"{r.actions:.0e}",
                str(r.qubits),
                f"{r.eps:g}",
                str(r.j0),
                f"{r.j0_eps:.3g}",
                f"{r.p_j0:.3f}",
                str(r.j_star),
                f"{r.p_star:.3f}",
                f"{r.q_star:.4g}",
                f"{r.q_noiseless:.4g}",
                f"{r.classical:.4g}",
                f"{r.advantage:.3g}",
                "-" if not r.sampled else f"{r.sampled_p:.3f} [{r.sampled_lo:.3f}, {r.sampled_hi:.3f}]",
                "-" if not r.sampled else f"{r.measured_q:.4g} +- {r.measured_q_se:.2g}",
            ]
        )
    return table[0], table[1:]
