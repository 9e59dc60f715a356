"""The traffic rules for one joint step of several qubots, checked move by move.

Why a scalar check beside the vectorised search (traffic/joint.py): the schedule must
re-check a leader's proposal against the table as it is when the proposal arrives, and
say in words which rule it breaks; the search scores all 5^k joint moves at once. The
two are tested to agree.

The rules: each target is a free cell of the map, the member's own cell or a neighbour
of it, and not held by anyone outside the group; no two members end on one cell; no two
members swap; a member may step onto another member's cell only if that member steps
out in the same joint move, and those follow relations have no cycle (a qubot enters a
cell only after its previous holder has left it, so a rotation can never be done); and
when the group is deadlocked, all waiting is no move.
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Sequence

from qubot_fleet.world.grid import Cell, World

__all__ = ["check_joint_move", "follow_order"]


def check_joint_move(
    world: World,
    cells: Sequence[Cell],
    targets: Sequence[Cell],
    occupied: Collection[Cell],
    *,
    deadlocked: bool = False,
) -> str | None:
    """None when the joint move keeps every rule; else the first rule it breaks, in words."""
    if len(cells) != len(targets):
        return f"{len(targets)} targets for {len(cells)} members"
    for i, (cell, target) in enumerate(zip(cells, targets)):
        if target != cell and (not world.is_free(target) or target not in world.neighbours(cell)):
            return f"member {i} cannot step from {list(cell)} to {list(target)}"
        if target != cell and target in occupied:
            return f"member {i}'s target {list(target)} is held outside the group"
    if len(set(targets)) != len(targets):
        return "two members end on one cell"
    where = {cell: i for i, cell in enumerate(cells)}
    for i, (cell, target) in enumerate(zip(cells, targets)):
        j = where.get(target)
        if j is not None and j != i and targets[j] == cell:
            return f"members {i} and {j} would swap"
    if follow_order(cells, targets) is None:
        return "the members' moves follow each other in a cycle"
    if deadlocked and all(t == c for c, t in zip(cells, targets)):
        return "the group is deadlocked: waiting together is no move"
    return None


def follow_order(cells: Sequence[Cell], targets: Sequence[Cell]) -> list[int] | None:
    """An order in which the members can step, each after the member whose cell it takes
    has left; None if the follow relation has a cycle."""
    where = {cell: i for i, cell in enumerate(cells)}
    after = {i: where[t] for i, t in enumerate(targets) if t != cells[i] and t in where and where[t] != i}
    order: list[int] = []
    placed: set[int] = set()
    for start in range(len(cells)):
        chain, i = [], start
        while i not in placed and i not in chain:
            chain.append(i)
            if i not in after:
                break
            i = after[i]
        else:
            if i in chain:
                return None
        placed.update(chain)
        order.extend(reversed(chain))
    return order


WAIT = 4  # the fifth joint action of a member: stay (0-3 are world.grid.ACTIONS)
IDLE_STEP = 0.5  # what stepping aside costs a member with no goal


def member_targets(world: World, cell: Cell) -> list[Cell]:
    """A member's five choices in action order (a blocked move is the cell itself)."""
    return [world.step(cell, a) for a in range(4)] + [cell]


def joint_cost(
    world: World,
    cells: Sequence[Cell],
    goals: Sequence[Cell | None],
    targets: Sequence[Cell],
    distances: Sequence[object],
) -> float:
    """Sum over members with a goal of 1 + the target's distance to it, plus `IDLE_STEP`
    for each goal-less member that moves. `distances[i]` indexes a cell to its distance."""
    total = 0.0
    for cell, goal, target, dist in zip(cells, goals, targets, distances):
        if goal is None:
            total += 0.0 if target == cell else IDLE_STEP
        else:
            total += 1.0 + float(dist[target])  # type: ignore[index]
    return total


def scan_joint_moves(
    world: World,
    cells: Sequence[Cell],
    goals: Sequence[Cell | None],
    occupied: Collection[Cell],
    distances: Sequence[object],
    *,
    deadlocked: bool,
) -> tuple[list[Cell], float, int] | None:
    """The lowest-cost valid joint move by a classical scan of all 5^k: (targets, cost,
    comparisons), or None when no joint move is valid. The reference the quantum search
    is checked against."""
    best: tuple[list[Cell], float] | None = None
    comparisons = 0
    choices = [member_targets(world, c) for c in cells]
    for combo in itertools.product(*choices):
        targets = list(combo)
        if check_joint_move(world, cells, targets, occupied, deadlocked=deadlocked) is not None:
            continue
        cost = joint_cost(world, cells, goals, targets, distances)
        comparisons += 1
        if best is None or cost < best[1]:
            best = (targets, cost)
    return None if best is None else (best[0], best[1], comparisons)
