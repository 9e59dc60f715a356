"""PIBT: priority inheritance with backtracking (Okumura, Machida, Defago and Tamura,
IJCAI 2019; the form of Okumura's LaCAM code, AAAI 2023).

Each tick, agents in descending priority each take the free neighbour (or their own
cell) nearest their goal. An agent that wants a cell another still stands on lends
that agent its priority: the other must move first, out of the way, and may not move
back into the asker's cell (no swap); if it cannot move at all, the asker tries its
next cell. Priorities: ticks since the agent last reached a goal, plus a fixed
fraction per agent to break ties; reaching the goal resets it. In a biconnected floor
every agent reaches its goal in finite time (the paper's Theorem); in one-cell aisles
and dead ends PIBT can livelock, which is one of the things the benchmark shows.

Stopped agents (goal None) are decided before anyone else: they stay, and their cells
are taken for the tick, so no one enters them or swaps with them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from qubot_fleet.traffic.floor import UNREACHABLE, Floor
from qubot_fleet.world.grid import Cell

__all__ = ["PIBTPlanner"]


class PIBTPlanner:
    def __init__(self, floor: Floor, seed: int = 0) -> None:
        self.floor = floor
        self._rng = np.random.default_rng(seed)
        self._eps: list[float] = []
        self._elapsed: list[int] = []
        self._goals: list[Cell | None] = []

    def _priorities(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[float]:
        n = len(positions)
        if len(self._eps) != n:
            self._eps = [float(x) for x in self._rng.random(n)]
            self._elapsed = [0] * n
            self._goals = [None] * n
        for i in range(n):
            if goals[i] != self._goals[i] or positions[i] == goals[i]:
                self._elapsed[i] = 0
            else:
                self._elapsed[i] += 1
        self._goals = list(goals)
        return [self._elapsed[i] + self._eps[i] for i in range(n)]

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
        priority = self._priorities(positions, goals)
        floor = self.floor.around_stopped(positions, goals)
        n = len(positions)
        now: dict[Cell, int] = {c: i for i, c in enumerate(positions)}
        nxt: list[Cell | None] = [None] * n
        taken: dict[Cell, int] = {}
        for i in range(n):
            if goals[i] is None:
                nxt[i] = positions[i]
                taken[positions[i]] = i

        def pibt(a: int, parent: int | None) -> bool:
            goal = goals[a]
            here = positions[a]
            if goal is None:  # a stopped agent: decided before anyone, so never asked
                return False
            h = floor.distances(goal)
            order = sorted(
                floor.options(here),
                key=lambda c: (h.get(c, UNREACHABLE), c in now and c != here, self._rng.random()),
            )
            for cell in order:
                if cell in taken:
                    continue
                if parent is not None and cell == positions[parent]:
                    continue  # the asker's cell: moving there would be a swap
                taken[cell] = a
                nxt[a] = cell
                other = now.get(cell)
                if other is not None and other != a and nxt[other] is None and not pibt(other, a):
                    continue  # it could not make room: try the next cell
                return True
            taken[here] = a
            nxt[a] = here
            return False

        for a in sorted(range(n), key=lambda i: -priority[i]):
            if nxt[a] is None:
                pibt(a, None)
        return [c if c is not None else positions[i] for i, c in enumerate(nxt)]
