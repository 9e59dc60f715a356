"""A one-shot MAPF instance and what a planner answers for it.

An instance is a floor, one start and one goal per agent, and the cells of stopped
agents (a dead or offline qubot: it never moves, so every path goes around it). A
solution is one path per agent (entry t is the cell at tick t) or a reason why there
is none: ``failed`` (the planner gave up, e.g. prioritized planning found no path for
a low-priority agent), ``budget`` (CBS ran out of nodes: not solved, which says
nothing about whether a solution exists), ``infeasible`` (provably none).

Sum of costs (Sharon et al. 2015): each agent's cost is the tick from which it stays
on its goal for good; waiting there afterwards is free.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from qubot_fleet.traffic.conflicts import ConflictCount, find_conflicts
from qubot_fleet.traffic.floor import Floor, distinct
from qubot_fleet.world.grid import Cell

__all__ = ["Instance", "Solution", "SolveStatus", "path_cost", "solved", "sum_of_costs"]

SolveStatus = Literal["solved", "failed", "budget", "infeasible"]


@dataclass(frozen=True, eq=False)
class Instance:
    floor: Floor
    starts: tuple[Cell, ...]
    goals: tuple[Cell, ...]
    stopped: tuple[Cell, ...] = ()

    def __post_init__(self) -> None:
        if len(self.starts) != len(self.goals):
            raise ValueError(f"{len(self.starts)} starts but {len(self.goals)} goals")
        for what, cells in (("start", self.starts), ("goal", self.goals), ("stopped agent", self.stopped)):
            self.floor.check_cells(cells, what)
        distinct([*self.starts, *self.stopped], "starts and stopped agents")
        distinct([*self.goals, *self.stopped], "goals and stopped agents")

    @property
    def agents(self) -> int:
        return len(self.starts)

    def conflicts(self, paths: Sequence[Sequence[Cell]]) -> ConflictCount:
        """The paths' conflicts, the stopped agents included (as agents after the movers)."""
        return find_conflicts([*paths, *([c] for c in self.stopped)])


@dataclass(frozen=True)
class Solution:
    status: SolveStatus
    paths: tuple[tuple[Cell, ...], ...] | None = None
    cost: int | None = None  # sum of costs when solved
    expanded: int = 0  # high-level nodes (CBS), searches (prioritized) or ticks (stepping)
    reason: str = ""

    @property
    def solved(self) -> bool:
        return self.status == "solved"


def path_cost(path: Sequence[Cell], goal: Cell) -> int:
    """The tick from which the path stays on ``goal``; a path that ends elsewhere is a bug."""
    if not path or path[-1] != goal:
        raise ValueError(f"path does not end on its goal {goal}")
    t = len(path) - 1
    while t > 0 and path[t - 1] == goal:
        t -= 1
    return t


def sum_of_costs(paths: Sequence[Sequence[Cell]], goals: Sequence[Cell]) -> int:
    return sum(path_cost(p, g) for p, g in zip(paths, goals, strict=True))


def solved(instance: Instance, paths: Sequence[Sequence[Cell]], expanded: int) -> Solution:
    """A Solution from paths, its cost counted once here for every planner."""
    frozen = tuple(tuple(p) for p in paths)
    return Solution("solved", frozen, sum_of_costs(frozen, instance.goals), expanded)
