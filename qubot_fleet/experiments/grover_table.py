"""The paper's Table 1, measured: planning cost per state, classical vs Grover.

Why measured and not only printed: the paper's quantum column is N_s sqrt(N_a); the
algorithm actually runs int(pi/(4 theta)) iterations on an n-qubit register with
2^n >= N_a (paper eq. 15) and fails with probability <= M/N, so a qubot that must
be sure pays for retries and for checking.  Each trial marks a random action,
runs the search on the simulator, measures, checks the candidate (one classical
query) and repeats until the action is found; the oracle queries spent are counted.

Dense rows evolve the full state vector.  The pre-measurement state is a
deterministic function of the marked action, so a dense row evolves ``evolutions``
distinct random marked actions and draws its trials' measurements from those
states; that is statistically identical to re-running each trial and keeps the
default run short.  Subspace rows re-simulate every trial.  Every dense evolution
is compared with the subspace path (max amplitude difference reported).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from qubot_fleet.progress import Progress
from qubot_fleet.quantum.exact import DenseGrover, SubspaceGrover, register_size
from qubot_fleet.quantum.grover import optimal_iterations

__all__ = [
    "COMPACT_HEADERS",
    "COMPACT_LEGEND",
    "CSV_FIELDS",
    "DEFAULT_ACTIONS",
    "HEADERS",
    "TableRow",
    "below_bound",
    "bound_line",
    "compact_rows",
    "fmt_count",
    "grover_table_row",
    "plot",
    "table_rows",
    "write_csv",
]

DEFAULT_ACTIONS = tuple(10**k for k in range(2, 9))


@dataclass(frozen=True)
class TableRow:
    actions: int
    qubits: int
    path: str
    trials: int
    evolutions: int
    iterations: int
    classical_paper: float  # N_s * N_a
    classical_measured: float  # N_s * mean queries of a random-order classical search, ~ N_s (N_a + 1)/2
    quantum_paper: float  # N_s * sqrt(N_a)
    grover_analytic: float  # N_s * int(pi / (4 theta))
    measured_queries: float  # N_s * mean queries per state, retries and checks included
    measured_per_state: float
    first_try_success: float
    success_analytic: float  # sin^2((2j + 1) theta)
    bound: float  # 1 - M / N_a
    max_amplitude_diff: float  # dense vs subspace (nan on subspace rows)
    seconds: float

    def as_dict(self) -> dict[str, float | int | str]:
        return asdict(self)


CSV_FIELDS = tuple(TableRow.__dataclass_fields__)


def _sample_from_cdf(cdf: np.ndarray, rng: np.random.Generator) -> int:
    return int(min(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"), cdf.size - 1))


def grover_table_row(
    n_actions: int,
    rng: np.random.Generator,
    *,
    n_states: int = 10_000,
    trials: int = 200,
    dense_max_qubits: int = 22,
    dense_budget: float = 2.0**30,
    progress: Progress | None = None,
) -> TableRow:
    """One column of Table 1 for ``n_actions`` (one marked action per state);
    progress(trials done, trials) as trials finish."""
    if n_actions < 2:
        raise ValueError(f"n_actions must be >= 2, got {n_actions}")
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    start = time.perf_counter()
    dim = register_size(n_actions, "qubits")
    qubits = dim.bit_length() - 1
    j = optimal_iterations(dim, 1)
    theta = math.asin(math.sqrt(1.0 / dim))
    dense = qubits <= dense_max_qubits
    queries = np.zeros(trials, dtype=np.int64)
    first_ok = np.zeros(trials, dtype=bool)
    max_diff = float("nan")
    if dense:
        evolutions = int(min(trials, max(1, dense_budget // max(1, dim * j))))
        max_diff = 0.0
        done = 0
        for e in range(evolutions):
            marked = int(rng.integers(n_actions))
            dense_path = DenseGrover(n_actions, [marked])
            dense_path.iterate(j)
            sub = SubspaceGrover(n_actions, [marked])
            sub.iterate(j)
            max_diff = max(max_diff, float(np.max(np.abs(dense_path.amplitudes() - sub.amplitudes()))))
            cdf = np.cumsum(np.abs(dense_path.amplitudes()) ** 2)
            share = trials // evolutions + (e < trials % evolutions)
            for t in range(done, done + share):
                attempts = 0
                while True:
                    attempts += 1
                    if _sample_from_cdf(cdf, rng) == marked:
                        break
                queries[t] = attempts * (j + 1)  # j oracle calls + 1 check per attempt
                first_ok[t] = attempts == 1
                if progress:
                    progress(t + 1, trials)
            done += share
    else:
        evolutions = trials
        for t in range(trials):
            marked = int(rng.integers(n_actions))
            path = SubspaceGrover(n_actions, [marked])
            attempts = 0
            while True:
                attempts += 1
                path.reset()
                path.iterate(j)
                if path.measure(rng) == marked:
                    break
            queries[t] = path.oracle_queries + attempts  # iterations counted by the path, + checks
            first_ok[t] = attempts == 1
            if progress:
                progress(t + 1, trials)
    per_state = float(np.mean(queries))
    # classical exhaustive search in a random order: the marked action sits at a uniform
    # position 1..N_a of the order, and every position up to it costs one oracle query
    classical = float(np.mean(rng.integers(1, n_actions + 1, size=trials)))
    return TableRow(
        actions=int(n_actions),
        qubits=qubits,
        path="dense" if dense else "subspace",
        trials=trials,
        evolutions=evolutions,
        iterations=j,
        classical_paper=float(n_states) * n_actions,
        classical_measured=float(n_states) * classical,
        quantum_paper=float(n_states) * math.sqrt(n_actions),
        grover_analytic=float(n_states) * j,
        measured_queries=float(n_states) * per_state,
        measured_per_state=per_state,
        first_try_success=float(np.mean(first_ok)),
        success_analytic=math.sin((2 * j + 1) * theta) ** 2,
        bound=1.0 - 1.0 / n_actions,
        max_amplitude_diff=max_diff,
        seconds=time.perf_counter() - start,
    )


HEADERS = (
    "N_a",
    "qubits",
    "path",
    "classical N_s*N_a",
    "classical measured",
    "paper N_s*sqrt(N_a)",
    "Grover N_s*j",
    "measured N_s*q",
    "q/state",
    "success",
    "analytic",
    "bound 1-M/N",
    "max|dense-sub|",
)


def fmt_count(x: float) -> str:
    """A count as the paper writes them: 1e4, 3e6, 3.16e5."""
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    e = math.floor(math.log10(abs(x)))
    m = x / 10**e
    return f"{m:.2f}e{e}" if abs(m - round(m)) > 0.005 else f"1e{e}" if round(m) == 1 else f"{round(m)}e{e}"


def table_rows(rows: Sequence[TableRow]) -> list[list[str]]:
    """A row per column of Table 1 under HEADERS."""
    return [
        [
            fmt_count(r.actions),
            str(r.qubits),
            r.path,
            fmt_count(r.classical_paper),
            fmt_count(r.classical_measured),
            fmt_count(r.quantum_paper),
            fmt_count(r.grover_analytic),
            fmt_count(r.measured_queries),
            f"{r.measured_per_state:.1f}",
            f"{r.first_try_success:.3f}",
            f"{r.success_analytic:.6f}",
            f"{r.bound:.6f}",
            "-" if math.isnan(r.max_amplitude_diff) else f"{r.max_amplitude_diff:.1e}",
        ]
        for r in rows
    ]


COMPACT_HEADERS = ("N_a", "qubits", "classical", "paper", "Grover", "measured", "q/state", "success", "1-M/N")
COMPACT_LEGEND = (
    "classical N_s*N_a and paper N_s*sqrt(N_a): the paper's counts; Grover N_s*j;\n"
    "measured: oracle queries (mean over trials); --wide: every column"
)


def compact_rows(rows: Sequence[TableRow]) -> list[list[str]]:
    """Table 1 in 80 columns under COMPACT_HEADERS: the paper's columns and what was measured."""
    return [
        [
            fmt_count(r.actions),
            str(r.qubits),
            fmt_count(r.classical_paper),
            fmt_count(r.quantum_paper),
            fmt_count(r.grover_analytic),
            fmt_count(r.measured_queries),
            f"{r.measured_per_state:.1f}",
            f"{r.first_try_success:.3f}",
            f"{r.bound:.6f}",
        ]
        for r in rows
    ]


def below_bound(rows: Sequence[TableRow]) -> list[TableRow]:
    """The columns whose first-try success is more than 3 binomial sd under 1 - M/N."""
    return [
        r for r in rows if r.first_try_success < r.bound - 3 * math.sqrt(r.bound * (1 - r.bound) / r.trials) - 1e-12
    ]


def bound_line(rows: Sequence[TableRow]) -> str:
    low = below_bound(rows)
    if not low:
        return "success vs bound: every column within 3 binomial sd of 1 - M/N or above"
    return "success vs bound: BELOW bound at N_a = " + ", ".join(fmt_count(r.actions) for r in low)


def write_csv(rows: Sequence[TableRow], path: Path) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(CSV_FIELDS))
        writer.writeheader()
        for r in rows:
            writer.writerow(r.as_dict())


def plot(rows: Sequence[TableRow], path: Path, n_states: int) -> None:
    """The four cost columns against N_a, log-log (needs matplotlib: ImportError otherwise)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r.actions for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.loglog(x, [r.classical_paper for r in rows], "s-", label="classical  N_s N_a")
    ax.loglog(x, [r.classical_measured for r in rows], "s:", label="classical, random order (measured)")
    ax.loglog(x, [r.quantum_paper for r in rows], "o--", label="paper  N_s sqrt(N_a)")
    ax.loglog(x, [r.grover_analytic for r in rows], "^-", label="Grover  N_s int(pi/4theta)")
    ax.loglog(x, [r.measured_queries for r in rows], "x:", label="measured (retries + checks)")
    ax.set_xlabel("number of actions N_a")
    ax.set_ylabel(f"oracle queries for {n_states} states")
    ax.set_title("Table 1: action search cost")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
