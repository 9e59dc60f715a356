"""Discrete-time conflict checks over paths: the traffic rules, read off positions.

A path is an agent's cell at t = 0, 1, 2, ...; after its last entry the agent stays
where it is (it sits at its goal, or it stopped). Three kinds are told apart:

* vertex: two agents in one cell at one t (k agents in one cell are k(k-1)/2 pairs);
* swap (edge): two agents exchange cells between t - 1 and t;
* following: an agent enters at t the cell another left at t (a chain moving as one).
  Classic MAPF allows it; the fleet forbids it (a qubot enters a cell only after the
  previous holder has left), so it is counted on its own and never as a conflict of
  the classic kinds. A swap is not also counted as following.

One tick's check (``step_conflicts``) is what the lifelong simulation runs after every
move; ``find_conflicts`` runs it over whole paths, so the two cannot disagree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from qubot_fleet.world.grid import Cell

__all__ = ["Conflict", "ConflictCount", "ConflictKind", "find_conflicts", "position", "step_conflicts"]

ConflictKind = Literal["vertex", "swap", "following"]


@dataclass(frozen=True)
class Conflict:
    """One pair of agents breaking one rule at tick t (for a move: the tick it ends at).

    For a vertex conflict ``cells`` is the shared cell; for a swap, the first agent's
    cells before and after; for following, the cell the follower entered.
    """

    kind: ConflictKind
    t: int
    agents: tuple[int, int]
    cells: tuple[Cell, ...]


@dataclass(frozen=True)
class ConflictCount:
    """Counts per kind, and the conflicts themselves (in order of t, then agents)."""

    vertex: int = 0
    swap: int = 0
    following: int = 0
    found: tuple[Conflict, ...] = field(default=(), repr=False)

    @property
    def classic(self) -> int:
        """Vertex and swap conflicts: what makes a set of paths invalid in classic MAPF."""
        return self.vertex + self.swap

    def __add__(self, other: ConflictCount) -> ConflictCount:
        return ConflictCount(
            self.vertex + other.vertex,
            self.swap + other.swap,
            self.following + other.following,
            self.found + other.found,
        )


def position(path: Sequence[Cell], t: int) -> Cell:
    """Where an agent is at t: its path's entry, or its last one once the path has ended."""
    return path[t] if t < len(path) else path[-1]


def step_conflicts(before: Sequence[Cell], after: Sequence[Cell], t: int = 1, *, keep: bool = True) -> ConflictCount:
    """The conflicts of one tick, every agent moving from ``before[i]`` to ``after[i]``
    (arriving at tick t). ``keep=False`` counts without building the list (the lifelong
    simulation's hot loop)."""
    if len(before) != len(after):
        raise ValueError(f"{len(before)} cells before a tick but {len(after)} after it")
    at_after: dict[Cell, list[int]] = {}
    for i, cell in enumerate(after):
        at_after.setdefault(cell, []).append(i)
    found: list[Conflict] = []
    vertex = swap = following = 0
    for cell, agents in at_after.items():
        if len(agents) > 1:
            for x in range(len(agents)):
                for y in range(x + 1, len(agents)):
                    vertex += 1
                    if keep:
                        found.append(Conflict("vertex", t, (agents[x], agents[y]), (cell,)))
    at_before: dict[Cell, list[int]] = {}
    for i, cell in enumerate(before):
        at_before.setdefault(cell, []).append(i)
    for i, (a, b) in enumerate(zip(before, after)):
        if a == b:
            continue
        for j in at_before.get(b, ()):
            if j == i or before[j] == after[j]:
                continue  # j stayed: a vertex conflict, counted above
            if after[j] == a:
                if i < j:  # each swapping pair once
                    swap += 1
                    if keep:
                        found.append(Conflict("swap", t, (i, j), (a, b)))
            elif after[j] != b:  # j left b as i entered it (j back in b would be a vertex conflict)
                following += 1
                if keep:
                    found.append(Conflict("following", t, (i, j), (b,)))
    return ConflictCount(vertex, swap, following, tuple(found))


def find_conflicts(paths: Sequence[Sequence[Cell]]) -> ConflictCount:
    """Every conflict of a set of paths (vertex ones from t = 0, moves from t = 1)."""
    if any(len(p) == 0 for p in paths):
        raise ValueError("every path needs at least its start cell")
    horizon = max((len(p) for p in paths), default=0)
    starts = [p[0] for p in paths]
    total = step_conflicts(starts, starts, 0)  # no one moved: only vertex conflicts at t = 0
    for t in range(1, horizon):
        total = total + step_conflicts([position(p, t - 1) for p in paths], [position(p, t) for p in paths], t)
    return total
