"""The joint moves of a group of qubots: which are legal under the traffic rules, and their cost.

Why a table of all 5^k joint moves and not a search tree: the leader of a deadlocked
group searches them on its MQCU by Durr-Hoyer, which needs one value per basis state
of its decision register; a classical leader scans the same table.  Either way the
table is the oracle, so it is built here once, vectorised over every joint move.

Encoding: member i's move a_i in 0..4 is world.grid.ACTIONS (up, down, left, right)
then WAIT; the joint move is ``sum_i a_i 5^i`` (member 0 is the lowest digit), so the
all-wait move is 5^k - 1.

A joint move is valid when (the fleet's traffic rules, docs/traffic.md):

* every target is a free map cell and not in ``occupied`` (cells of non-members);
* no two members target one cell (vertex rule; a waiting member targets its own cell,
  so this rule also forbids following a member that stays);
* no two members swap cells (edge rule);
* no cycle of members each entering the cell of the next: a qubot enters a cell only
  after its holder has left it, so a rotation has no first mover;
* when the group is ``deadlocked``, not the all-wait move (it is the deadlock).

Cost: for a member with a goal, 1 + d_i(target), d_i the BFS distance to its goal on
the map with ``occupied`` as walls (UNREACHABLE when the goal cannot be reached); an
idle member (goal None) costs IDLE_MOVE_COST per move and nothing for waiting, and
IN_THE_WAY more wherever it ends on a cell closer to a goal member's goal than that
member stands (so an idle qubot asked to yield steps out of the way, not along it);
among joint moves of equal cost, the one that brings the lowest member nearest to its
goal (`tie_weight`).  An
invalid joint move costs INVALID, larger than any sum of valid costs: Durr-Hoyer
needs finite values.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from qubot_fleet.world.frontier import bfs_distances
from qubot_fleet.world.grid import ACTIONS, DELTAS, Cell, World

__all__ = [
    "BASE",
    "IDLE_MOVE_COST",
    "INVALID",
    "IN_THE_WAY",
    "MAX_MEMBERS",
    "MOVES",
    "UNREACHABLE",
    "WAIT",
    "JointSpace",
    "decode",
    "encode",
    "execution_order",
    "refusal",
    "tie_weight",
]

MOVES: tuple[str, ...] = (*ACTIONS, "wait")
WAIT = len(ACTIONS)
BASE = len(MOVES)
MAX_MEMBERS = 7  # 5^7 = 78,125 joint moves (contract.traffic.MAX_GROUP)
IDLE_MOVE_COST = 0.5
IN_THE_WAY = 1.0  # an idle member ending on a cell closer to a goal member's goal than that member is
# A member whose goal cannot be reached from its target: more than any route on a map of
# up to 10^6 cells; INVALID exceeds MAX_MEMBERS such members, so no valid move reaches it.
UNREACHABLE = 1e6
INVALID = 1e9


def encode(moves: Sequence[int]) -> int:
    """The joint index of per-member moves (0..4 each, member 0 the lowest digit)."""
    index = 0
    for i, a in enumerate(moves):
        if not 0 <= int(a) < BASE:
            raise ValueError(f"member {i}: a move is 0..{BASE - 1}, got {a!r}")
        index += int(a) * BASE**i
    return index


def decode(index: int, k: int) -> tuple[int, ...]:
    """Per-member moves of joint index ``index`` over ``k`` members."""
    if not 0 <= int(index) < BASE**k:
        raise ValueError(f"joint index must be in [0, {BASE**k}), got {index!r}")
    return tuple((int(index) // BASE**i) % BASE for i in range(k))


@dataclass(frozen=True)
class JointSpace:
    """Every joint move of one group: validity and cost, one entry per joint index.

    ``steps[i, a]`` is member i's target cell for move a; ``valid`` and ``costs`` are
    (5^k,) arrays.  Built by ``JointSpace.build``; pure values, so the leader and a
    checker get the same table.
    """

    cells: tuple[Cell, ...]
    goals: tuple[Cell | None, ...]
    steps: np.ndarray
    valid: np.ndarray
    costs: np.ndarray

    @property
    def k(self) -> int:
        return len(self.cells)

    @property
    def size(self) -> int:
        return int(self.costs.size)

    @property
    def all_wait(self) -> int:
        return self.size - 1

    def moves(self, index: int) -> tuple[int, ...]:
        return decode(index, self.k)

    def target_cells(self, index: int) -> tuple[Cell, ...]:
        return tuple((int(self.steps[i, a, 0]), int(self.steps[i, a, 1])) for i, a in enumerate(self.moves(index)))

    @classmethod
    def build(
        cls,
        world: World,
        members: Sequence[tuple[Cell, Cell | None]],
        occupied: Collection[Cell],
        *,
        deadlocked: bool,
    ) -> JointSpace:
        """The table for ``members`` ((cell, goal or None) each) among ``occupied`` cells.

        Vectorised as a k-dimensional grid of shape (5,) * k whose axis k-1-i is member
        i's move, so the C-order flattening is the base-5 index with member 0 lowest.
        """
        k = len(members)
        if not 1 <= k <= MAX_MEMBERS:
            raise ValueError(f"a group has 1..{MAX_MEMBERS} members, got {k}")
        cells = tuple((int(c[0]), int(c[1])) for c, _ in members)
        goals = tuple(None if g is None else (int(g[0]), int(g[1])) for _, g in members)
        free = _free_cells(world, cells, goals, occupied)
        steps = np.empty((k, BASE, 2), dtype=np.int64)
        ok = np.zeros((k, BASE), dtype=bool)
        cost = np.zeros((k, BASE))
        rank = np.zeros((k, BASE))  # the tie-break: lower members' distances weigh more
        dists = [None if goal is None else bfs_distances(free, [goal]) for goal in goals]
        ahead = [(d, float(d[c])) for d, c in zip(dists, cells) if d is not None]  # each goal member's way
        for i, cell in enumerate(cells):
            dist = dists[i]
            for a in range(BASE):
                dr, dc = DELTAS[a] if a < WAIT else (0, 0)
                t = (cell[0] + dr, cell[1] + dc)
                steps[i, a] = t
                ok[i, a] = a == WAIT or (0 <= t[0] < world.rows and 0 <= t[1] < world.cols and bool(free[t]))
                if dist is None:
                    in_way = ok[i, a] and any(float(d[t]) < here_d for d, here_d in ahead)
                    cost[i, a] = (0.0 if a == WAIT else IDLE_MOVE_COST) + (IN_THE_WAY if in_way else 0.0)
                elif ok[i, a]:
                    d = float(dist[t])
                    cost[i, a] = 1.0 + (d if np.isfinite(d) else UNREACHABLE)
                    rank[i, a] = (k - i) * min(d, float(world.rows * world.cols)) if np.isfinite(d) else 0.0
        ids = steps[:, :, 0] * world.cols + steps[:, :, 1]  # (k, 5) target cell ids
        here = ids[:, WAIT]

        def axis(i: int, row: np.ndarray) -> np.ndarray:
            shape = [1] * k
            shape[k - 1 - i] = BASE
            return row.reshape(shape)

        grid = (BASE,) * k
        valid = np.ones(grid, dtype=bool)
        total = np.zeros(grid)
        for i in range(k):
            valid &= axis(i, ok[i])
            total = total + axis(i, cost[i]) + tie_weight(world, k) * axis(i, rank[i])
        for i in range(k):
            for j in range(i + 1, k):
                ti, tj = axis(i, ids[i]), axis(j, ids[j])
                valid &= ti != tj  # vertex
                valid &= ~((ti == here[j]) & (tj == here[i]))  # edge: a swap
        for cycle in _cycles(ids, here):
            rot = np.ones(grid, dtype=bool)  # every member of the cycle enters the next's cell
            for i, j in zip(cycle, cycle[1:] + cycle[:1]):
                rot = rot & axis(i, ids[i] == here[j])
            valid &= ~rot
        flat = valid.reshape(-1)
        if deadlocked:
            flat[-1] = False
        costs = np.where(flat, total.reshape(-1), INVALID)
        for arr in (steps, flat, costs):
            arr.setflags(write=False)
        return cls(cells, goals, steps, flat, costs)


def _free_cells(
    world: World, cells: tuple[Cell, ...], goals: tuple[Cell | None, ...], occupied: Collection[Cell]
) -> np.ndarray:
    """The map's free cells less ``occupied``, after checking the members against them."""
    held = {(int(r), int(c)) for r, c in occupied}
    for i, cell in enumerate(cells):
        if not world.is_free(cell):
            raise ValueError(f"member {i}: cell {cell} is blocked or off the grid")
        if cell in held:
            raise ValueError(f"member {i}: cell {cell} is also listed as occupied")
    if len(set(cells)) != len(cells):
        raise ValueError("two members hold one cell")
    for i, goal in enumerate(goals):
        if goal is not None and not (0 <= goal[0] < world.rows and 0 <= goal[1] < world.cols):
            raise ValueError(f"member {i}: goal {goal} is off the grid")
    free = ~world.blocked
    for r, c in held:
        if 0 <= r < world.rows and 0 <= c < world.cols:
            free[r, c] = False
    return free


def _cycles(ids: np.ndarray, here: np.ndarray) -> list[list[int]]:
    """Every simple cycle of >= 3 members in which each can step into the next's cell.

    Why enumerate: a rotation needs each member of the cycle to make the one move into
    its successor's cell, so each cycle forbids one fixed combination of moves; members
    on a grid form few of them (length 2 is the swap, ruled out on its own).  Each cycle
    is listed once, from its smallest member.
    """
    k = len(here)
    succ = [[j for j in range(k) if j != i and bool((ids[i, :WAIT] == here[j]).any())] for i in range(k)]
    found: list[list[int]] = []

    def extend(path: list[int]) -> None:
        for j in succ[path[-1]]:
            if j == path[0] and len(path) >= 3:
                found.append(list(path))
            elif j > path[0] and j not in path:
                extend([*path, j])

    for s in range(k):
        extend([s])
    return found


def tie_weight(world: World, k: int) -> float:
    """How much the priority tie-break weighs: below any real difference of costs (at least
    0.5) whatever the distances, so it only orders joint moves of equal cost.

    Why a tie-break at all: two qubots head-on in a one-cell corridor conserve the sum of
    their distances whichever way they shuffle, so every joint move that moves them both
    costs the same; picking among those at random makes them swing back and forth. With
    the lower member's progress preferred (members come in id order), one side yields
    every time until the other is through.
    """
    return 0.25 / (k * k * world.rows * world.cols + 1.0)


def execution_order(cells: Sequence[Cell], targets: Sequence[Cell]) -> tuple[int, ...]:
    """Members that move, in an order where each enters a cell its holder has already left.

    Waiting members are left out.  Raises ValueError for targets no order can execute
    (two members on one cell, a swap, a rotation, or entering the cell of a member that
    stays): what ``JointSpace`` calls invalid.
    """
    here = [(int(r), int(c)) for r, c in cells]
    there = [(int(r), int(c)) for r, c in targets]
    if len(here) != len(there):
        raise ValueError("one target per member")
    if len(set(there)) != len(there):
        raise ValueError("two members target one cell")
    pending = [i for i in range(len(here)) if there[i] != here[i]]
    held = set(here)
    order: list[int] = []
    while pending:
        ready = [i for i in pending if there[i] not in held]
        if not ready:
            raise ValueError(f"members {pending} wait on each other's cells (a swap or a rotation)")
        for i in ready:
            held.discard(here[i])
            held.add(there[i])
            order.append(i)
        pending = [i for i in pending if i not in ready]
    return tuple(order)


def refusal(
    world: World,
    members: Sequence[tuple[Cell, Cell | None]],
    occupied: Collection[Cell],
    targets: Sequence[Cell],
    *,
    deadlocked: bool,
) -> str | None:
    """Why the schedule must refuse a proposed joint move (one line), or None when it is legal.

    The same rules as ``JointSpace`` checked on one move, without the 5^k table: what a
    schedule needs to check a leader's proposal against the cells as they are now.
    """
    cells = [(int(c[0]), int(c[1])) for c, _ in members]
    there = [(int(r), int(c)) for r, c in targets]
    if len(there) != len(cells):
        return f"{len(there)} cells proposed for {len(cells)} members"
    held = {(int(r), int(c)) for r, c in occupied}
    for i, (a, b) in enumerate(zip(cells, there)):
        if abs(a[0] - b[0]) + abs(a[1] - b[1]) > 1:
            return f"member {i}: {list(b)} is not one move from {list(a)}"
        if not world.is_free(b):
            return f"member {i}: {list(b)} is blocked or off the grid"
        if b != a and b in held:
            return f"member {i}: {list(b)} is held by a qubot outside the group"
    if deadlocked and there == cells:
        return "every member waits: that is the deadlock"
    try:
        execution_order(cells, there)
    except ValueError as exc:
        return str(exc)
    return None
