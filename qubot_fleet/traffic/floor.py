"""The floor the planners share: free cells, their neighbours, and cost-to-go tables.

Why not the World's own BFS: every planner asks "how far is this cell from that goal"
thousands of times per tick, so each goal's table is computed once per floor (a BFS over
the free cells) and kept; the cells a dead or offline qubot holds are not walls of the
map, so they stay on the floor and each planner treats them as occupied.

Cells are ``(row, col)`` as everywhere in the project; a move is one of the four
4-connected steps or a wait (the agent stays), each taking one tick.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence

from qubot_fleet.world.grid import DELTAS, Cell, World

__all__ = ["UNREACHABLE", "Floor", "distinct"]

UNREACHABLE = 1 << 30  # the distance of a cell no path reaches: larger than any real one


class Floor:
    """The free cells of one world and their BFS tables (one per goal, built on demand).

    ``closed`` cells are taken out of the floor (the cells of stopped agents, as a
    planner's own view: distances then run around them).
    """

    def __init__(self, world: World, closed: frozenset[Cell] = frozenset()) -> None:
        self.world = world
        self.rows = world.rows
        self.cols = world.cols
        self.closed = closed
        free = [c for c in world.free_cells() if c not in closed]
        self.free: frozenset[Cell] = frozenset(free)
        self.cells: tuple[Cell, ...] = tuple(free)
        self._moves: dict[Cell, tuple[Cell, ...]] = {
            cell: tuple((cell[0] + dr, cell[1] + dc) for dr, dc in DELTAS if (cell[0] + dr, cell[1] + dc) in self.free)
            for cell in free
        }
        self._options = {cell: (*moves, cell) for cell, moves in self._moves.items()}
        self._tables: dict[Cell, dict[Cell, int]] = {}
        self._views: dict[frozenset[Cell], Floor] = {}

    def without(self, cells: Iterable[Cell]) -> Floor:
        """This floor with ``cells`` closed as well (itself when there are none)."""
        closed = self.closed | frozenset(cells)
        return self if closed == self.closed else Floor(self.world, closed)

    def around_stopped(self, positions: Sequence[Cell], goals: Sequence[Cell | None]) -> Floor:
        """The floor with every stopped agent's cell (goal None) closed, kept per set of
        such cells: a planner's distances then lead around a dead qubot, not into it."""
        stopped = frozenset(c for c, g in zip(positions, goals) if g is None)
        view = self._views.get(stopped)
        if view is None:
            view = self._views[stopped] = self.without(stopped)
        return view

    def neighbours(self, cell: Cell) -> tuple[Cell, ...]:
        """Free cells one move away (the world's ACTIONS order)."""
        return self._moves[cell]

    def options(self, cell: Cell) -> tuple[Cell, ...]:
        """Where an agent at ``cell`` may be one tick later: the neighbours, then ``cell``."""
        return self._options[cell]

    def distances(self, goal: Cell) -> dict[Cell, int]:
        """Moves from each reachable free cell to ``goal`` (cells not in the table: unreachable)."""
        table = self._tables.get(goal)
        if table is None:
            if goal not in self.free:
                raise ValueError(f"goal {goal} is not a free cell of {self.world.name}")
            table = {goal: 0}
            queue = deque([goal])
            while queue:
                cur = queue.popleft()
                d = table[cur] + 1
                for nxt in self._moves[cur]:
                    if nxt not in table:
                        table[nxt] = d
                        queue.append(nxt)
            self._tables[goal] = table
        return table

    def distance(self, a: Cell, b: Cell) -> int:
        """Moves from a to b on the empty floor (UNREACHABLE when no path exists)."""
        return self.distances(b).get(a, UNREACHABLE)

    def check_cells(self, cells: Iterable[Cell], what: str) -> None:
        """Every cell free, or a ValueError naming the first that is not."""
        for cell in cells:
            if cell not in self.free:
                raise ValueError(f"{what} {cell} is not a free cell of {self.world.name}")

    def check_move(self, agent: int, before: Cell, after: Cell) -> None:
        """A planner's answer is a wait or one 4-connected move onto a free cell."""
        if after != before and after not in self._moves[before]:
            raise ValueError(f"agent {agent}: {before} -> {after} is not a move on {self.world.name}")


def distinct(cells: Sequence[Cell], what: str) -> None:
    """No two agents start (or end) on one cell: a MAPF instance's precondition."""
    seen: dict[Cell, int] = {}
    for i, cell in enumerate(cells):
        if cell in seen:
            raise ValueError(f"{what}: agents {seen[cell]} and {i} share cell {cell}")
        seen[cell] = i
