"""Conflict-based search (Sharon, Stern, Felner and Sturtevant, AIJ 2015): optimal sum of
costs, here as the reference every other planner's cost is divided by.

The high level is a best-first search over a constraint tree: a node is a set of
constraints per agent (agent i may not be in cell v at t; may not move u -> v arriving
at t) and each agent's cheapest path under its own constraints (space-time A*, the
constraints as its reservation table). The first conflict of a node's paths (the
earliest t; vertex before swap) splits it in two, one child forbidding it to each of
the two agents. Nodes are taken by cost, ties by fewer conflicts, then by age; the
first conflict-free node popped is optimal. Following is allowed, as in the paper.

A node budget bounds the search: ``budget`` means "not solved within N nodes" and is
not a claim that no solution exists. Stopped agents are walls for everyone.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

from qubot_fleet.traffic.conflicts import Conflict
from qubot_fleet.traffic.instance import Instance, Solution, solved, sum_of_costs
from qubot_fleet.traffic.spacetime import Reservations, space_time_astar
from qubot_fleet.world.grid import Cell

__all__ = ["DEFAULT_NODES", "solve_cbs"]

DEFAULT_NODES = 20_000


@dataclass(frozen=True)
class _Constraint:
    agent: int
    cell: Cell
    t: int
    came_from: Cell | None = None  # an edge constraint: the move came_from -> cell arriving at t


def solve_cbs(instance: Instance, max_nodes: int = DEFAULT_NODES) -> Solution:
    """The optimal paths, or ``budget`` after ``max_nodes`` expanded nodes, or
    ``infeasible`` when some agent cannot reach its goal even alone."""
    n = instance.agents
    root_paths: list[list[Cell]] = []
    for i in range(n):
        path = _low_level(instance, i, ())
        if path is None:
            return Solution("infeasible", reason=f"agent {i} cannot reach its goal {instance.goals[i]}")
        root_paths.append(path)
    tick = 0
    heap: list[tuple[int, int, int, tuple[_Constraint, ...], list[list[Cell]]]] = []

    def push(constraints: tuple[_Constraint, ...], paths: list[list[Cell]]) -> None:
        nonlocal tick
        tick += 1
        cost = sum_of_costs(paths, instance.goals)
        heapq.heappush(heap, (cost, _count(instance, paths), tick, constraints, paths))

    push((), root_paths)
    expanded = 0
    while heap:
        _, conflicts, _, constraints, paths = heapq.heappop(heap)
        if conflicts == 0:
            return solved(instance, paths, expanded)
        if expanded >= max_nodes:
            return Solution("budget", expanded=expanded, reason=f"not solved within {max_nodes} CBS nodes")
        expanded += 1
        first = _first_conflict(instance, paths)
        for c in _split(first):
            mine = (*constraints, c)
            path = _low_level(instance, c.agent, [k for k in mine if k.agent == c.agent])
            if path is None:
                continue
            child = list(paths)
            child[c.agent] = path
            push(mine, child)
    return Solution("infeasible", expanded=expanded, reason="every branch of the constraint tree is closed")


def _count(instance: Instance, paths: list[list[Cell]]) -> int:
    return instance.conflicts(paths).classic


def _first_conflict(instance: Instance, paths: list[list[Cell]]) -> Conflict:
    found = [c for c in instance.conflicts(paths).found if c.kind != "following"]
    return min(found, key=lambda c: (c.t, c.kind != "vertex", c.agents))


def _split(conflict: Conflict) -> list[_Constraint]:
    """The two constraints that each resolve the conflict for one of its agents (a stopped
    agent is never constrained: its side of the split is dropped)."""
    i, j = conflict.agents
    if conflict.kind == "vertex":
        cell = conflict.cells[0]
        return [_Constraint(i, cell, conflict.t), _Constraint(j, cell, conflict.t)]
    a, b = conflict.cells  # i moved a -> b, j moved b -> a
    return [_Constraint(i, b, conflict.t, a), _Constraint(j, a, conflict.t, b)]


def _low_level(
    instance: Instance, agent: int, constraints: tuple[_Constraint, ...] | list[_Constraint]
) -> list[Cell] | None:
    if agent >= instance.agents:
        return None  # a stopped agent (find_conflicts lists them after the movers) cannot yield
    table = Reservations()
    for cell in instance.stopped:
        table.hold(cell, 0)
    for c in constraints:
        if c.came_from is None:
            table.block(c.cell, c.t)
        else:
            table.block_move(c.came_from, c.cell, c.t)
    return space_time_astar(instance.floor, instance.starts[agent], instance.goals[agent], table)
