"""Optimal sum of costs by brute force over joint states: the check on CBS.

Dijkstra over (every agent's cell, which agents are done). A done agent stands on its
goal and never moves again; an agent on its goal may become done at no cost; each tick
costs one per agent not yet done. So a plan's cost is the sum over agents of the tick
from which each stays on its goal, the sum of costs CBS minimises, and the search is
exact with nothing shared with CBS's code but the floor. The joint moves of k agents
are 5^k per state, so this is for tiny instances only (``max_states`` guards it).
Joint moves are legal when no two agents share a cell and no two swap; following is
allowed (classic MAPF, as CBS).
"""

from __future__ import annotations

import heapq
import itertools

from qubot_fleet.traffic.instance import Instance, Solution
from qubot_fleet.world.grid import Cell

__all__ = ["optimal_cost_bruteforce"]

_State = tuple[tuple[Cell, ...], int]  # cells, bit mask of done agents


def optimal_cost_bruteforce(instance: Instance, max_states: int = 200_000) -> Solution:
    """The optimal sum of costs (``cost``; no paths), ``infeasible``, or ``budget``."""
    floor = instance.floor
    n = instance.agents
    goals = instance.goals
    walls = set(instance.stopped)
    everyone = (1 << n) - 1
    start: _State = (tuple(instance.starts), 0)
    best: dict[_State, int] = {start: 0}
    heap: list[tuple[int, int, _State]] = [(0, 0, start)]
    tick = 0
    while heap:
        cost, _, state = heapq.heappop(heap)
        if best.get(state, cost + 1) < cost:
            continue
        cells, done = state
        if done == everyone:
            return Solution("solved", cost=cost, expanded=len(best))
        if len(best) > max_states:
            return Solution("budget", expanded=len(best), reason=f"more than {max_states} joint states")
        successors: list[tuple[int, _State]] = []
        for i in range(n):  # declaring an agent on its goal done is free
            if not done >> i & 1 and cells[i] == goals[i]:
                successors.append((0, (cells, done | 1 << i)))
        choices = [
            (cells[i],) if done >> i & 1 else tuple(c for c in floor.options(cells[i]) if c not in walls)
            for i in range(n)
        ]
        step = n - bin(done).count("1")
        for nxt in itertools.product(*choices):
            if len(set(nxt)) < n:
                continue
            if any(
                nxt[i] == cells[j] and nxt[j] == cells[i]
                for i in range(n)
                for j in range(i + 1, n)
                if nxt[i] != cells[i]
            ):
                continue
            successors.append((step, (nxt, done)))
        for extra, succ in successors:
            c = cost + extra
            if c < best.get(succ, c + 1):
                best[succ] = c
                tick += 1
                heapq.heappush(heap, (c, tick, succ))
    return Solution("infeasible", expanded=len(best), reason="no joint plan brings every agent to its goal")
