"""Independent agents: each takes a step down its own shortest path, blind to the others.

Why it is here: with no traffic rules at all no agent ever waits, so its throughput is
the ceiling every real planner is measured under, and its conflict counts are what
the rules prevent. Stopped agents stay where they are (the others still run into them).
"""

from __future__ import annotations

from collections.abc import Sequence

from qubot_fleet.traffic.floor import UNREACHABLE, Floor
from qubot_fleet.world.grid import Cell

__all__ = ["IndependentPlanner"]


class IndependentPlanner:
    """Greedy descent of each goal's BFS table (ties: the world's ACTIONS order)."""

    def __init__(self, floor: Floor, seed: int = 0) -> None:
        self.floor = floor

    def step(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> list[Cell]:
        out = []
        for cell, goal in zip(positions, goals):
            if goal is None or cell == goal:
                out.append(cell)
                continue
            h = self.floor.distances(goal)
            out.append(min(self.floor.options(cell), key=lambda c: h.get(c, UNREACHABLE)))
        return out
