"""The greedy policy's checks: where its route goes, how long it is, and whether it
reached the optimum and kept it (the convergence rules of the learning runs).

Why a module of its own: the training loop asks these after every episode, the study's
measures and the cooperative fleets ask them too, and they need only the world.
"""

from __future__ import annotations

import numpy as np

from qubot_fleet.world.grid import Cell, World

__all__ = ["converged_episode", "first_streak", "greedy_lengths", "greedy_path"]


def converged_episode(greedy: np.ndarray, optimum: int, window: int | None = None) -> int | None:
    """1-based episode from which the greedy length equals the optimum to the end.

    With a window, that final run must also be at least ``window`` episodes long.
    """
    ok = np.asarray(greedy) == optimum
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.nonzero(~ok)[0]
    first = 1 if bad.size == 0 else int(bad[-1]) + 2
    if window is not None and ok.size - first + 1 < window:
        return None
    return first


def first_streak(greedy: np.ndarray, optimum: int, window: int) -> int | None:
    """1-based episode at which the first run of ``window`` optimal greedy lengths began.

    Why beside ``converged_episode``: this is what a run with early stop reports (it
    stops at the end of that first run), so comparing the two on one full-horizon run
    shows whether early stop would change the verdict, without a second run.
    """
    ok = (np.asarray(greedy) == optimum).astype(np.int64)
    if ok.size < window:
        return None
    c = np.concatenate([[0], np.cumsum(ok)])
    full = np.nonzero(c[window:] - c[:-window] == window)[0]  # windows starting at j, all optimal
    return int(full[0]) + 1 if full.size else None


def greedy_lengths(world: World, policy: np.ndarray, start: int, goal: int) -> np.ndarray:
    """Moves the greedy policy of each row takes from start to goal; -1 if it never arrives.

    policy: (n, S) action per state.  Why binary lifting: a deterministic policy either
    reaches the goal within S - 1 moves or loops forever, so we compose the policy's
    next-state map with itself log2(S) times (the goal made absorbing) and read the
    hitting time off bit by bit: a dozen numpy gathers instead of S rollout steps.
    """
    policy = np.asarray(policy)
    n, n_states = policy.shape
    if start == goal:
        return np.zeros(n, dtype=np.int64)
    n_actions = world.transitions.shape[1]
    nxt = world.transitions.take(policy + np.arange(0, n_states * n_actions, n_actions))
    nxt[:, goal] = goal
    base = (np.arange(n) * n_states)[:, None]  # flat row offsets: take beats 2-D gathers
    jumps = [nxt]
    for _ in range(1, max(1, n_states.bit_length())):
        prev = jumps[-1]
        jumps.append(prev.take(prev + base))
    rows = base[:, 0]
    pos = np.full(n, start, dtype=np.int64)
    length = np.zeros(n, dtype=np.int64)
    for k in range(len(jumps) - 1, -1, -1):
        cand = jumps[k].take(rows + pos)
        short = cand != goal
        pos = np.where(short, cand, pos)
        length += short.astype(np.int64) << k
    arrived = nxt.take(rows + pos) == goal
    return np.where(arrived, length + 1, -1)


def greedy_path(
    world: World, table: np.ndarray, start: Cell | None = None, goal: Cell | None = None
) -> list[Cell] | None:
    """Cells visited by the greedy policy of one (rows, cols, A) table; None if it loops."""
    start = world.start if start is None else start
    goal = world.goal if goal is None else goal
    policy = np.argmax(np.asarray(table).reshape(world.n_states, -1), axis=1)
    s, g = world.index(start), world.index(goal)
    path, seen = [world.cell(s)], {s}
    while s != g:
        s = int(world.transitions[s, policy[s]])
        if s in seen:
            return None
        seen.add(s)
        path.append(world.cell(s))
    return path
