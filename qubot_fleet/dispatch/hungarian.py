"""Who gets which task in a batch auction: a minimum-cost bipartite matching.

A round of the batch auction (`auction.py`) ends with a cost matrix, N tasks by M
qubots, each entry a bid or `inf` where that qubot may not have that task (declined,
pinned elsewhere, the task's peer, not asked). The award is the matching that places as
many tasks as can be placed and, among those, has the least total cost.

The algorithm is the Hungarian method in its shortest-augmenting-path form (Kuhn-Munkres
with row and column potentials, as Jonker and Volgenant organise it): rows are added one
at a time, each by a Dijkstra-like search for the cheapest augmenting path over reduced
costs, so the whole costs O(n^2 m) for n rows and m >= n columns, here n = N and
m = M + N (see below), each inner step one numpy operation over the columns. It starts
from the row minima (each row's cheapest column while unclaimed), so in a typical round
only the rows that want a taken qubot are searched for. Why not
scipy's `linear_sum_assignment`: scipy is not a runtime dependency, and the matrices are
small (N <= 64 tasks a round).

Rectangular and partial: every task gets a column of its own ("left unplaced") at a cost
`big` larger than the spread of any two matchings' real totals (N times the spread of
the costs, plus one), so the square-or-wide problem always has a solution, a matching
with one more placed task is always cheaper than any with fewer, and a task nobody can
take simply keeps its own column. Every number stays finite whatever finite costs come
in: costs so large that N of them could overflow are first scaled by a power of two
(exact, and a matching's order is unchanged by scaling), so `big`, the potentials and
every sum are finite, and a round never fails on its arithmetic.

Priorities are matched level by level, highest first, each level on the qubots the
levels above left (`match_by_level`): a higher-priority task is never left unplaced in
favour of a lower one that a qubot could have taken instead.

Ties are deterministic: the search takes the first cheapest column, columns are the
qubots in id order, so for a single task the lowest qubot id wins among equal bids, and
the same bids always give the same award. Between tasks, rows are in queue order and
the "unplaced" columns in reverse (the newest row's first): rows are added oldest
first, and when placing a newer task at equal cost would push an older one out, the
search ends on the newer task's own column, so of two tasks wanting one qubot at equal
cost the older gets it (pinned tasks run in the order they were submitted).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["match_by_level", "min_cost_matching"]


def _assign(a: np.ndarray) -> np.ndarray:
    """Rows -> columns of a full row assignment of least total cost; `a` is n x m with
    n <= m and at least one finite entry a row can reach. Returns col[i] for each row."""
    n, m = a.shape
    inf = np.inf
    u = np.zeros(n + 1)  # row potentials (index 0 unused)
    v = np.zeros(m + 1)  # column potentials (column 0: the virtual start)
    p = np.zeros(m + 1, dtype=np.int64)  # p[j]: the row (1-based) holding column j, 0 none
    way = np.zeros(m + 1, dtype=np.int64)
    # Start from row minima (feasible duals) and give each row its cheapest column while
    # that is unclaimed (a tight edge): most rows of a round are placed so, and only the
    # rest need an augmenting search.
    u[1:] = a.min(axis=1)
    todo = []
    for i, j in enumerate(np.argmin(a, axis=1), start=1):
        if p[j + 1] == 0:
            p[j + 1] = i
        else:
            todo.append(i)
    for i in todo:
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, inf)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = a[i0 - 1] - u[i0] - v[1:]  # reduced costs from row i0 to every column
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            masked = np.where(free, minv[1:], inf)
            j1 = int(np.argmin(masked)) + 1  # the first cheapest: ties to the lowest column
            delta = masked[j1 - 1]
            if not np.isfinite(delta):  # cannot happen with a finite column per row
                raise ValueError("no finite augmenting path")
            u[p[used]] += delta
            v[used] -= delta
            minv[~used] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:  # flip the augmenting path
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
    col = np.full(n, -1, dtype=np.int64)
    for j in range(1, m + 1):
        if p[j]:
            col[p[j] - 1] = j - 1
    return col


def min_cost_matching(cost: np.ndarray) -> list[int | None]:
    """For each row (task) the column (qubot) it gets, or None: the most rows placed,
    then the least total cost. `cost` is N x M, `inf` (or nan) where a pair may not be."""
    c = np.asarray(cost, dtype=float)
    if c.ndim != 2:
        raise ValueError(f"cost must be a matrix, got shape {c.shape}")
    n, m = c.shape
    if n == 0:
        return []
    c = np.where(np.isfinite(c), c, np.inf)
    finite = np.isfinite(c)
    if m == 0 or not finite.any():
        return [None] * n
    c = _within_range(c, finite)
    lo = float(c[finite].min())
    big = n * (float(c[finite].max()) - lo) + 1.0  # one more placed row beats any cost difference
    a = np.full((n, m + n), np.inf)
    a[:, :m] = c - lo  # potentials start at 0: costs from 0 (the same shift for every placed row)
    a[np.arange(n), m + n - 1 - np.arange(n)] = big  # row i's own "unplaced" column, the newest row's first
    col = _assign(a)
    return [int(j) if j < m else None for j in col]


_TOP_EXPONENT = 900  # finite costs are brought under 2**900: N of them, and their potentials, stay finite


def _within_range(c: np.ndarray, finite: np.ndarray) -> np.ndarray:
    """`c` scaled by a power of two (exact: only exponents change) so that its largest
    magnitude is below 2**_TOP_EXPONENT; as it is when already so (every real bid)."""
    top = float(np.abs(c[finite]).max())
    exponent = int(np.frexp(top)[1])
    if exponent <= _TOP_EXPONENT:
        return c
    return np.ldexp(c, _TOP_EXPONENT - exponent)


def match_by_level(levels: Sequence[int], cost: np.ndarray) -> list[int | None]:
    """`min_cost_matching` one priority level at a time, highest level first, each on the
    columns the levels above left free. `levels[i]` is row i's priority."""
    c = np.asarray(cost, dtype=float)
    n = c.shape[0]
    if len(levels) != n:
        raise ValueError(f"{len(levels)} levels for {n} rows")
    out: list[int | None] = [None] * n
    taken: set[int] = set()
    for level in sorted(set(levels), reverse=True):
        rows = [i for i in range(n) if levels[i] == level]
        cols = [j for j in range(c.shape[1]) if j not in taken]
        if not cols:
            break
        got = min_cost_matching(c[np.ix_(rows, cols)])
        for r, k in zip(rows, got, strict=True):
            if k is not None:
                out[r] = cols[k]
                taken.add(cols[k])
    return out
