"""Space-time A* against a reservation table: one agent's path around others' paths.

The table holds what is taken: vertex reservations (cell at t), edge reservations (a
move a -> b arriving at t, so the reverse move is a swap) and goal holds (an agent that
arrived for good owns its goal from then on). Prioritized planning fills it path by
path; CBS fills one per agent with that agent's constraints; the search is the same.

The search's states are (cell, t). Past the table's horizon (the last reserved tick)
nothing changes with time any more, so states with t >= horizon are folded into one
per cell: the search stays finite, and an unreachable goal ends in None instead of a
search forever. Costs: each tick costs 1, except waiting at the goal once there
(sum-of-costs convention: an agent's cost is its arrival time for good). Ties in f go
to the larger t (the deeper node), which finds a straight path first.

With ``window`` W (windowed planning, RHCR) the table is read only up to W ticks
ahead and the search stops at t = W: the best state there by g + h wins, so the path
is W ticks long whatever the goal's distance.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterable, Sequence

from qubot_fleet.traffic.floor import Floor
from qubot_fleet.world.grid import Cell

__all__ = ["Reservations", "space_time_astar"]


class Reservations:
    """Cells and moves taken at given ticks, and cells held for good from a tick on.

    With ``gap`` a reserved path also takes each of its cells one tick before and one
    after the agent is there: no one enters a cell in the tick its holder leaves it (no
    following, the fleet's rule; it rules out swaps too). Then the cells the agents
    stand on when planning starts (``stand``) are theirs for that tick and the next, so
    an agent planned early cannot enter the cell of one planned later as it leaves.
    """

    def __init__(self, *, gap: bool = False) -> None:
        self.gap = gap
        self._vertex: set[tuple[Cell, int]] = set()
        self._edge: set[tuple[Cell, Cell, int]] = set()
        self._held: dict[Cell, int] = {}
        self._last: dict[Cell, int] = {}  # the last tick each cell is reserved at
        self._standing: dict[Cell, int] = {}  # cell -> the agent on it at tick t0
        self._t0 = 0
        self.horizon = 0

    def stand(self, cell: Cell, t0: int, agent: int) -> None:
        """``agent`` is on ``cell`` at t0 (every stand of one table has the same t0)."""
        self._standing[cell] = agent
        self._t0 = t0

    def block(self, cell: Cell, t: int) -> None:
        """No one (else) may be in ``cell`` at t."""
        self._vertex.add((cell, t))
        self._last[cell] = max(self._last.get(cell, -1), t)
        self.horizon = max(self.horizon, t)

    def block_move(self, a: Cell, b: Cell, t: int) -> None:
        """No one (else) may move a -> b arriving at t."""
        self._edge.add((a, b, t))
        self.horizon = max(self.horizon, t)

    def hold(self, cell: Cell, t: int) -> None:
        """``cell`` is taken from t on, forever (an agent at its goal, or a stopped one)."""
        self._held[cell] = min(self._held.get(cell, t), t)
        self.horizon = max(self.horizon, t)

    def reserve_path(self, path: Sequence[Cell], start: int = 0, *, hold: bool = True) -> None:
        """Take every cell of a path (entry k at tick start + k) and its moves' reverses;
        with ``hold``, its last cell from its last tick on."""
        for k, cell in enumerate(path):
            self.block(cell, start + k)
            if self.gap:
                self.block(cell, start + k + 1)
                if k:
                    self.block(cell, start + k - 1)
            if k:
                self.block_move(cell, path[k - 1], start + k)  # the reverse move would be a swap
        if hold and path:
            self.hold(path[-1], start + len(path) - 1)

    def free(self, cell: Cell, t: int, agent: int | None = None) -> bool:
        held = self._held.get(cell)
        if (held is not None and t >= held) or (cell, t) in self._vertex:
            return False
        if self._standing and t <= self._t0 + self.gap:
            return self._standing.get(cell, agent) == agent
        return True

    def can_move(self, a: Cell, b: Cell, t: int, agent: int | None = None) -> bool:
        """The move a -> b arriving at t is not reserved against (b free at t, no swap)."""
        return self.free(b, t, agent) and (a, b, t) not in self._edge

    def stay_ok(self, cell: Cell, t: int) -> bool:
        """Staying in ``cell`` from t on is never in anyone's way."""
        return cell not in self._held and self._last.get(cell, -1) <= t

    def blocked_cells(self) -> Iterable[Cell]:
        return self._held.keys()


def space_time_astar(
    floor: Floor,
    start: Cell,
    goal: Cell,
    table: Reservations,
    *,
    start_time: int = 0,
    window: int | None = None,
    max_expansions: int = 200_000,
    agent: int | None = None,
) -> list[Cell] | None:
    """A cheapest path from ``start`` at ``start_time`` to ``goal`` that the table allows
    (entry k is the cell at start_time + k), or None if none exists (or the search ran
    out of ``max_expansions``). Without a window the path ends on the goal at a tick
    from which staying there is allowed forever. ``agent`` names the searcher for the
    table's ``stand`` entries (its own cell is not in its way)."""
    h = floor.distances(goal)
    if start not in h:
        return None
    if not table.free(start, start_time, agent):
        return None
    end = None if window is None else start_time + window
    # past the table's last tick, states with t >= fold are one per cell (a window bounds t itself)
    fold = max(table.horizon, start_time) + 1 if end is None else end + 1
    tick = 0
    root = (start, start_time)
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None] = {root: None}
    g_of: dict[tuple[Cell, int], int] = {root: 0}
    heap: list[tuple[int, int, int, Cell, int]] = [(h[start], -start_time, tick, start, start_time)]
    expansions = 0
    while heap:
        f, _, _, cell, t = heapq.heappop(heap)
        key = (cell, t)
        g = g_of[key]
        if f > g + h[cell]:
            continue  # a stale entry: this state was reached more cheaply since
        if end is not None and t >= end:
            return _unwind(parent, key)
        if end is None and cell == goal and table.stay_ok(cell, t):
            return _unwind(parent, key)
        expansions += 1
        if expansions > max_expansions:
            return None
        nt = t + 1
        for nxt in floor.options(cell):
            if end is not None and nt > end:
                continue
            if not table.can_move(cell, nxt, nt, agent):
                continue
            ng = g + (0 if nxt == cell == goal else 1)
            nkey = (nxt, nt if nt < fold else fold)
            old = g_of.get(nkey)
            if old is not None and old <= ng:
                continue
            g_of[nkey] = ng
            parent[nkey] = key
            tick += 1
            heapq.heappush(heap, (ng + h[nxt], -nt, tick, nxt, nkey[1]))
    return None


def _unwind(parent: dict[tuple[Cell, int], tuple[Cell, int] | None], key: tuple[Cell, int]) -> list[Cell]:
    out: list[Cell] = []
    node: tuple[Cell, int] | None = key
    while node is not None:
        out.append(node[0])
        node = parent[node]
    return out[::-1]
