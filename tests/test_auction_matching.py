"""The batch auction's matching against a brute-force optimum on small random instances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from qubot_fleet.dispatch.hungarian import match_by_level, min_cost_matching


def brute(cost: np.ndarray) -> tuple[int, float]:
    """(most rows placed, least total cost among those) by trying every partial injection."""
    n, m = cost.shape
    best = (0, 0.0)
    for k in range(1, min(n, m) + 1):
        for rows in itertools.combinations(range(n), k):
            for cols in itertools.permutations(range(m), k):
                total = sum(cost[r, c] for r, c in zip(rows, cols, strict=True))
                if np.isfinite(total) and (k > best[0] or (k == best[0] and total < best[1])):
                    best = (k, float(total))
    return best


def check(cost: np.ndarray, got: list[int | None]) -> tuple[int, float]:
    cols = [c for c in got if c is not None]
    assert len(cols) == len(set(cols)), "a qubot got two tasks"
    assert all(np.isfinite(cost[r, c]) for r, c in enumerate(got) if c is not None), "an infeasible pair"
    return len(cols), float(sum(cost[r, c] for r, c in enumerate(got) if c is not None))


def instance(rng: np.random.Generator, n: int, m: int, p_inf: float, integer: bool) -> np.ndarray:
    cost = rng.integers(0, 6, size=(n, m)).astype(float) if integer else rng.uniform(0, 50, size=(n, m))
    cost[rng.random((n, m)) < p_inf] = np.inf
    return cost


@pytest.mark.parametrize("seed", range(6))
def test_matches_the_brute_force_optimum(seed: int) -> None:
    """Square, tall (more tasks) and wide (more qubots), with infeasible pairs and many
    ties (small integer costs): same number placed and same total cost as brute force."""
    rng = np.random.default_rng(seed)
    shapes = [(n, m) for n in range(1, 6) for m in range(1, 6)]
    for n, m in shapes:
        for p_inf in (0.0, 0.3, 0.7):
            cost = instance(rng, n, m, p_inf, integer=bool(rng.integers(2)))
            k, total = check(cost, min_cost_matching(cost))
            bk, btotal = brute(cost)
            assert k == bk, (cost, k, bk)
            assert total == pytest.approx(btotal, abs=1e-9), (cost, total, btotal)


def test_edges_and_ties() -> None:
    assert min_cost_matching(np.zeros((0, 3))) == []
    assert min_cost_matching(np.zeros((2, 0))) == [None, None]
    assert min_cost_matching(np.full((2, 2), np.inf)) == [None, None]
    assert min_cost_matching(np.array([[4.0, 4.0, 4.0]])) == [0]  # equal bids: the lowest column (qubot id)
    # a task only one qubot can take gets it, though another task bid lower there
    assert min_cost_matching(np.array([[1.0, 2.0], [0.0, np.inf]])) == [1, 0]


def test_levels_place_higher_priority_first() -> None:
    """One qubot, two tasks: the plain matching takes the cheaper, the levels the higher."""
    cost = np.array([[9.0], [1.0]])
    assert min_cost_matching(cost) == [None, 0]
    assert match_by_level([7, 5], cost) == [0, None]
    # within a level the cost decides; the level below gets what is left
    cost = np.array([[3.0, 1.0, np.inf], [1.0, 3.0, np.inf], [0.0, 0.0, 2.0]])
    assert match_by_level([5, 5, 1], cost) == [1, 0, 2]


@pytest.mark.parametrize("seed", range(4))
def test_levels_never_skip_a_placeable_higher_task(seed: int) -> None:
    """Per level, as many tasks placed as brute force finds on the qubots left above."""
    rng = np.random.default_rng(100 + seed)
    for _ in range(40):
        n, m = int(rng.integers(1, 6)), int(rng.integers(1, 6))
        cost = instance(rng, n, m, 0.4, integer=True)
        levels = [int(x) for x in rng.integers(0, 3, size=n)]
        got = match_by_level(levels, cost)
        check(cost, got)
        taken: set[int] = set()
        for level in sorted(set(levels), reverse=True):
            rows = [i for i in range(n) if levels[i] == level]
            cols = [j for j in range(m) if j not in taken]
            placed = sum(1 for r in rows if got[r] is not None)
            assert placed == (brute(cost[np.ix_(rows, cols)])[0] if cols else 0)
            taken |= {got[r] for r in rows if got[r] is not None}  # type: ignore[misc]
