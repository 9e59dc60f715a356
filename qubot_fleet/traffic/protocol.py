"""The traffic protocol's values, as the pure core sees them (the wire's are in contract/traffic.py).

Why separate from the wire models: the schedule and the qubot's client are pure and sit
below the contract, so they speak frozen dataclasses; the nodes translate field by field.
The rules these values carry are in docs/traffic.md; in short, a qubot enters only a
cell that the latest reply granted to it, and every ask is also a report of what it holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from qubot_fleet.world.grid import Cell

__all__ = [
    "HOLDER_STATUSES",
    "MAX_GROUP",
    "Answer",
    "Ask",
    "HolderStatus",
    "Member",
    "Problem",
    "Proposal",
    "Report",
]

MAX_GROUP = 7  # members of one joint search: 5^7 = 78,125 joint moves

HolderStatus = Literal["moving", "waiting", "idle", "busy", "offline", "gone"]
HOLDER_STATUSES: tuple[HolderStatus, ...] = ("moving", "waiting", "idle", "busy", "offline", "gone")
STOPPED: frozenset[str] = frozenset({"offline", "gone"})  # cannot move: others route around them


@dataclass(frozen=True)
class Report:
    """What a qubot says of itself: where it is and which grants it still holds.

    `report` counts up over one incarnation (`boot_ns`); a report older than the newest
    seen is stale and changes nothing. `granted` are the cells of its latest reply it has
    not entered; `status` is its QubotState status (idle, busy, offline).
    """

    qubot: str
    boot_ns: int
    report: int
    cell: Cell
    granted: tuple[Cell, ...] = ()
    status: str = "idle"
    goal: Cell | None = None
    moving: bool = False


@dataclass(frozen=True)
class Proposal:
    """A leader's joint move for a group: each member's next cell, in the problem's order."""

    group: int
    cells: tuple[Cell, ...]
    method: str  # grover | classical
    oracle_queries: int = 0
    classical_queries: int = 0


@dataclass(frozen=True)
class Ask:
    """A report and the cells wanted next (a path from the report's cell)."""

    report: Report
    want: tuple[Cell, ...] = ()
    proposal: Proposal | None = None


@dataclass(frozen=True)
class Member:
    qubot: str
    cell: Cell
    goal: Cell | None  # None: an idle member, content anywhere


@dataclass(frozen=True)
class Problem:
    """A group for its leader to search: the members and the cells near them held by others."""

    group: int
    members: tuple[Member, ...]
    occupied: tuple[Cell, ...] = ()
    deadlocked: bool = True  # the members wait in a cycle: waiting together is no move


@dataclass(frozen=True)
class Answer:
    """The schedule's reply: every cell the qubot may enter now, and why not the rest."""

    qubot: str
    report: int
    ready: bool = True
    granted: tuple[Cell, ...] = ()
    blocked: Cell | None = None
    blocked_by: str | None = None
    blocker: HolderStatus | None = None
    static: tuple[Cell, ...] = ()
    directive: Cell | None = None
    lead: Problem | None = None
    refused: str | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)
