"""The traffic schedule's rows: a holder's cells, its wait, its directive, its group.

Why apart from the schedule (`schedule.py`): these are the records its rules read and
write; the group search (`groups.py`) reads them too, without the schedule.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from qubot_fleet.traffic.protocol import HolderStatus, Member
from qubot_fleet.world.grid import Cell


@dataclass
class Wait:
    cell: Cell
    holder: str
    since_ns: int


@dataclass
class Directive:
    cell: Cell
    group: int
    until_ns: int


@dataclass
class Group:
    group: int
    leader: str
    members: tuple[Member, ...]
    deadlocked: bool
    until_ns: int


@dataclass
class Holder:
    qubot: str
    boot_ns: int
    cell: Cell
    report: int
    granted: dict[Cell, int] = field(default_factory=dict)  # cell -> the report number it was granted at
    status: str = "idle"
    moving: bool = False
    goal: Cell | None = None
    alive: bool = True
    confirmed: bool = True  # reported since this schedule started (a restored row is not)
    wait: Wait | None = None
    directive: Directive | None = None

    def cells(self) -> set[Cell]:
        return {self.cell, *self.granted}


@dataclass(frozen=True)
class HolderView:
    """One row of the table, for status views, the ledger and tests."""

    qubot: str
    boot_ns: int
    report: int
    cell: Cell
    granted: tuple[Cell, ...]
    status: HolderStatus
    waiting_for: str | None
    wait_cell: Cell | None
    directive: Cell | None
    confirmed: bool


def status_of(h: Holder) -> HolderStatus:
    """What a holder is doing, as the protocol names it (a gone token first)."""
    if not h.alive:
        return "gone"
    if h.status == "offline":
        return "offline"
    if h.wait is not None:
        return "waiting"
    if h.moving:
        return "moving"
    return "busy" if h.status == "busy" else "idle"
