"""The Grover family a qubot plans with: known-M search, BBHT, Durr-Hoyer minimum.

Why here and not in the robot: these are quantum subroutines with a cost, and the
cost is the point of the paper (Table 1).  Every call returns how many oracle
queries it used, counted the way the literature counts them: one per Grover iterate
(the phase oracle) plus one per classical check of a measured candidate.

Registers: N items live on n = ceil(log2 N) qubits (paper eq. 15) unless
``register="items"`` asks for an N-dimensional register; padding states >= N are
never marked.  ``method`` picks the simulator path ('dense', 'subspace', 'auto').
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from qubot_fleet.quantum.exact import DenseGrover, GroverPath, make_path, register_size
from qubot_fleet.quantum.grover import optimal_iterations

__all__ = [
    "DurrHoyerRounds",
    "MinimumResult",
    "Round",
    "SearchResult",
    "bbht_search",
    "durr_hoyer_budget",
    "durr_hoyer_expected",
    "durr_hoyer_minimum",
    "grover_pays",
    "grover_search",
]

BBHT_LAMBDA = 6.0 / 5.0


@dataclass(frozen=True)
class SearchResult:
    """Outcome of one search.

    index:          the measured basis index (the candidate action).
    found:          whether index is marked (the simulator knows; a caller pays one
                    classical query to learn it, see oracle_queries).
    oracle_queries: Grover iterates applied plus classical checks made.
    iterations:     Grover iterates of the last round.
    rounds:         measure-and-check rounds (1 for a known-M search).
    success_probability: probability of measuring a marked index in the last round.
    register_size:  D, the number of basis states searched.
    method:         'dense' or 'subspace'.
    """

    index: int
    found: bool
    oracle_queries: int
    iterations: int
    rounds: int
    success_probability: float
    register_size: int
    method: str


@dataclass(frozen=True)
class Round:
    """One BBHT round of Durr-Hoyer: the oracle marks T[i] < T[threshold]; j iterates."""

    threshold: int
    marked: np.ndarray  # sorted indices, read-only
    iterations: int


@dataclass(frozen=True)
class MinimumResult:
    """Outcome of Durr-Hoyer minimum finding over a value array."""

    index: int
    value: float
    oracle_queries: int
    rounds: int
    improvements: int
    budget: int
    queries_to_last_improvement: int = 0  # when y last moved: the cost had the qubot known to stop


def _method_name(path: GroverPath) -> str:
    return "dense" if isinstance(path, DenseGrover) else "subspace"


def grover_search(
    n_items: int,
    marked: np.ndarray | list[int] | int,
    rng: np.random.Generator,
    *,
    iterations: int | None = None,
    method: str = "auto",
    register: str = "qubits",
) -> SearchResult:
    """Grover search with a known number M of marked items: int(pi/(4 theta)) iterates.

    sin^2(theta) = M/D.  Failure probability is at most M/D (Boyer et al. 1998).
    oracle_queries counts the iterates only; verifying the answer costs one more
    classical query, which the caller pays if it needs to know.
    """
    marked_arr = np.atleast_1d(np.asarray(marked, dtype=np.int64))
    path = make_path(n_items, marked_arr, method, register)
    m = int(path.marked.size)
    j = optimal_iterations(path.dim, m) if iterations is None else int(iterations)
    if j < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations}")
    path.iterate(j)
    p = path.success_probability()
    index = path.measure(rng)
    found = bool(np.isin(index, path.marked))
    return SearchResult(index, found, path.oracle_queries, j, 1, p, path.dim, _method_name(path))


def bbht_search(
    n_items: int,
    marked: np.ndarray | list[int] | int,
    rng: np.random.Generator,
    *,
    max_queries: int | None = None,
    lam: float = BBHT_LAMBDA,
    method: str = "auto",
    register: str = "qubits",
) -> SearchResult:
    """Boyer-Brassard-Hoyer-Tapp search for an unknown number of marked items.

    m = 1; repeat: j uniform in [0, m), j iterates from uniform, measure, check
    (one query); on failure m <- min(lam m, sqrt(D)).  Expected O(sqrt(D/M)) queries.
    With no marked item it would never stop, so it gives up after ``max_queries``
    (default ceil(9 sqrt(D)) + 1) and returns found=False.
    """
    if not 1.0 < lam < 4.0 / 3.0:
        raise ValueError(f"lam must be in (1, 4/3), got {lam}")
    marked_arr = np.atleast_1d(np.asarray(marked, dtype=np.int64))
    path = make_path(n_items, marked_arr, method, register)
    budget = int(math.ceil(9.0 * math.sqrt(path.dim))) + 1 if max_queries is None else int(max_queries)
    if budget < 1:
        raise ValueError(f"max_queries must be >= 1, got {max_queries}")
    return _bbht(path, rng, budget, lam)


def _bbht(path: GroverPath, rng: np.random.Generator, budget: int, lam: float) -> SearchResult:
    m = 1.0
    cap = math.sqrt(path.dim)
    rounds = 0
    j = 0
    p = 0.0
    index = 0
    while True:
        j = int(rng.integers(0, max(1, math.ceil(m))))  # uniform in [0, m)
        j = min(j, budget - path.oracle_queries - 1)
        if j < 0:
            break
        path.reset()
        path.iterate(j)
        p = path.success_probability()
        index = path.measure(rng)
        path.oracle_queries += 1  # the classical check of the candidate
        rounds += 1
        k = np.searchsorted(path.marked, index)
        if k < path.marked.size and path.marked[k] == index:
            return SearchResult(index, True, path.oracle_queries, j, rounds, p, path.dim, _method_name(path))
        m = min(lam * m, cap)
        if path.oracle_queries >= budget:
            break
    return SearchResult(index, False, path.oracle_queries, max(j, 0), rounds, p, path.dim, _method_name(path))


def durr_hoyer_budget(n_items: int) -> int:
    """ceil(22.5 sqrt(N) + 1.4 lg^2 N): enough queries for the minimum with p >= 1/2."""
    n = max(1, int(n_items))
    return int(math.ceil(22.5 * math.sqrt(n) + 1.4 * math.log2(n) ** 2)) if n > 1 else 1


def grover_pays(n_items: int) -> bool:
    """Whether Durr-Hoyer's budget over ``n_items`` values is at most a classical scan's
    N - 1 comparisons: the one rule for searching quantumly or scanning (true from N = 741)."""
    n = int(n_items)
    return n > 1 and durr_hoyer_budget(n) <= n - 1


def durr_hoyer_expected(n_items: int) -> float:
    """(45/4) sqrt(N) + (7/10) lg^2 N: Durr and Hoyer's bound on the expected queries to the
    minimum; the budget is twice it, so that Markov's inequality gives p >= 1/2."""
    n = max(1, int(n_items))
    return 11.25 * math.sqrt(n) + 0.7 * math.log2(n) ** 2 if n > 1 else 1.0


class DurrHoyerRounds:
    """Durr-Hoyer's classical control, one BBHT round at a time, for whoever runs the rounds.

    Why a state machine: on a qubot the rounds run on the decision QCU's own register
    and the actuator's measurement is each round's outcome (robot.decision), while
    ``durr_hoyer_minimum`` runs them on a Grover path; both must follow the same rules,
    written once here.  ``start(y)`` sets the first threshold (a uniformly random
    index); then ``next_round`` says which oracle (T[i] < T[y]: ``marked``) and how
    many iterates (j uniform in [0, m), clipped to the budget) the next round applies,
    and ``record(outcome)`` pays j + 1 queries (the iterates and the classical check),
    moves y when T[outcome] < T[y] (a new BBHT, m = 1) or else grows m <- min(lam m,
    sqrt(D)).  Outcomes >= N (padding states of the register) are never an
    improvement.  It stops when the budget is spent.
    """

    def __init__(
        self, values: np.ndarray | list[float], *, max_queries: int | None = None, register: str = "qubits"
    ) -> None:
        t = np.asarray(values, dtype=np.float64).reshape(-1)
        if t.size < 1:
            raise ValueError("durr_hoyer_minimum needs at least one value")
        if not np.all(np.isfinite(t)):
            raise ValueError("durr_hoyer_minimum values must be finite")
        self.values = t
        self.n = int(t.size)
        self.dim = register_size(self.n, register)
        self.budget = durr_hoyer_budget(self.n) if max_queries is None else int(max_queries)
        if self.budget < 1:
            raise ValueError(f"max_queries must be >= 1, got {max_queries}")
        self.y = -1
        self.m = 1.0
        self.used = self.rounds = self.improvements = self.last = 0
        self.done = False
        self._pending: Round | None = None
        self._marked: tuple[int, np.ndarray] | None = None

    def start(self, y: int) -> None:
        if not 0 <= int(y) < self.n:
            raise ValueError(f"the first threshold must be an index in [0, {self.n}), got {y}")
        self.y = int(y)

    @property
    def choices(self) -> int:
        """How many iteration counts the next round draws from (uniform in [0, ceil m))."""
        return max(1, math.ceil(self.m))

    def next_round(self, rng: np.random.Generator | None = None, *, iterations: int | None = None) -> Round | None:
        """The next round (j drawn from ``rng``, or given), or None when the budget is spent."""
        if self.y < 0:
            raise RuntimeError("start(y) first")
        if self._pending is not None:
            raise RuntimeError("record the pending round's outcome first")
        if self.done:
            return None
        if iterations is None:
            if rng is None:
                raise ValueError("next_round needs rng or iterations")
            iterations = int(rng.integers(0, self.choices))
        j = min(int(iterations), self.budget - self.used - 1)
        if j < 0:
            self.done = True
            return None
        if self._marked is None or self._marked[0] != self.y:
            marked = np.flatnonzero(self.values < self.values[self.y])
            marked.setflags(write=False)
            self._marked = (self.y, marked)
        self._pending = Round(self.y, self._marked[1], j)
        return self._pending

    def record(self, outcome: int) -> bool:
        """The measured index of the pending round; True when it improved y."""
        rnd = self._pending
        if rnd is None:
            raise RuntimeError("no round is pending")
        self._pending = None
        self.used += rnd.iterations + 1
        self.rounds += 1
        x = int(outcome)
        improved = 0 <= x < self.n and self.values[x] < self.values[self.y]
        if improved:
            self.y, self.m = x, 1.0
            self.improvements += 1
            self.last = self.used
        else:
            self.m = min(BBHT_LAMBDA * self.m, math.sqrt(self.dim))
        if self.used >= self.budget:
            self.done = True
        return bool(improved)

    def key(self) -> tuple[int, float, int, bool]:
        """What decides the future: two machines with equal keys behave the same from here."""
        return (self.y, self.m, self.used, self.done)

    def copy(self) -> DurrHoyerRounds:
        other = copy.copy(self)
        return other

    def result(self) -> MinimumResult:
        return MinimumResult(
            self.y, float(self.values[self.y]), self.used, self.rounds, self.improvements, self.budget, self.last
        )


def durr_hoyer_minimum(
    values: np.ndarray | list[float],
    rng: np.random.Generator,
    *,
    max_queries: int | None = None,
    method: str = "auto",
    register: str = "qubits",
) -> MinimumResult:
    """Durr-Hoyer minimum finding: how a qubot picks the action of least cost.

    y = a uniform random index; repeat BBHT with the oracle T[i] < T[y] and move y to
    what it finds, until the query budget (default durr_hoyer_budget(N)) is spent.
    Returns the last y; it is the minimum with probability >= 1/2 (in practice far
    more).  Ties: any index holding the minimum value counts as the minimum.  The
    rounds run on a Grover path (``method``); ``DurrHoyerRounds`` holds the rules.
    """
    machine = DurrHoyerRounds(values, max_queries=max_queries, register=register)
    machine.start(int(rng.integers(machine.n)))
    path = None
    threshold = -1
    while (rnd := machine.next_round(rng)) is not None:
        if path is None or rnd.threshold != threshold:  # a new BBHT: a new oracle
            path, threshold = make_path(machine.n, rnd.marked, method, register), rnd.threshold
        path.reset()
        path.iterate(rnd.iterations)
        machine.record(path.measure(rng))
    return machine.result()
