"""The traffic schedule's messages (contract version 4; docs/traffic.md has the protocol).

A qubot never enters a cell the schedule has not granted to it. It asks on
`mainframe/traffic` (a query: TrafficRequest in, TrafficReply out) with what it holds and
the cells it wants next; every request is also a report, so the schedule learns from it
which cells the qubot has left. The reply is the whole truth of the qubot's grants: a
cell not in `granted` is not the qubot's to enter. A directive on `qubot/<id>/traffic`
(a put, repeated until obeyed or withdrawn) asks an idle qubot to step aside; it is only
an invitation: the step is made under a grant like any other.

When qubots wait on each other in a cycle, or on an idle qubot, the schedule names a
group and its leader (`lead` in the leader's reply). The leader searches the group's
joint moves on its MQCU and proposes one (`proposal`); the schedule checks it against
the table as it is then and turns it into grants and directives, or refuses it.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from qubot_fleet.contract.bounds import U64
from qubot_fleet.contract.messages import MAX_GRANTED, Cell, Id, Message, Nanos, now_ns

__all__ = [
    "MAX_GROUP",
    "MAX_STATIC",
    "JointMember",
    "JointMove",
    "JointProblem",
    "TrafficDirective",
    "TrafficHolder",
    "TrafficReply",
    "TrafficRequest",
    "TrafficTable",
]

MAX_GROUP = 7  # qubots in one joint search: 5^7 = 78,125 joint moves
MAX_STATIC = 256  # cells of stopped qubots in one reply

HolderStatus = Literal["moving", "waiting", "idle", "busy", "offline", "gone"]


class JointMove(Message):
    """A leader's proposal: each member's next cell, in the problem's member order."""

    group: U64
    cells: list[Cell] = Field(min_length=2, max_length=MAX_GROUP)
    method: Literal["grover", "classical"]
    oracle_queries: U64 = Field(0, description="oracle queries the search spent (Grover iterates + checks)")
    classical_queries: U64 = Field(0, description="what a classical scan of the same joint moves costs")


class TrafficRequest(Message):
    """A qubot's report (where it is, what it holds) and its ask (the cells it wants next)."""

    qubot: Id
    world: Annotated[str, Field(max_length=128)] | None = Field(None, description="the map it is on: one floor per map")
    boot_ns: Nanos = Field(description="the qubot process's start: a new value is a new incarnation")
    report: U64 = Field(description="counts up per incarnation over requests and states")
    cell: Cell
    granted: list[Cell] = Field(default_factory=list, max_length=MAX_GRANTED, description="held beyond `cell`")
    want: list[Cell] = Field(
        default_factory=list, max_length=MAX_GRANTED, description="cells it asks for, a path from `cell`"
    )
    goal: Cell | None = None
    moving: bool = Field(False, description="it runs a task that moves (it will ask again)")
    proposal: JointMove | None = None
    stamp_ns: Nanos = Field(default_factory=now_ns)


class JointMember(Message):
    qubot: Id
    cell: Cell
    goal: Cell | None = Field(None, description="None: an idle member, content anywhere")


class JointProblem(Message):
    """A group for its leader to search: members, and the cells near them held by others."""

    group: U64
    members: list[JointMember] = Field(min_length=2, max_length=MAX_GROUP)
    occupied: list[Cell] = Field(default_factory=list, max_length=MAX_STATIC)
    deadlocked: bool = Field(True, description="the members wait in a cycle: all waiting is no move")


class TrafficReply(Message):
    qubot: Id
    report: U64 = Field(description="the request's `report`, echoed")
    ready: bool = Field(True, description="false while the schedule rebuilds after a restart: nothing is granted")
    granted: list[Cell] = Field(
        default_factory=list, max_length=MAX_GRANTED, description="every cell it may enter now, beyond its own"
    )
    blocked: Cell | None = Field(None, description="the first wanted cell not granted")
    blocked_by: Id | None = None
    blocker: HolderStatus | None = None
    static: list[Cell] = Field(
        default_factory=list, max_length=MAX_STATIC, description="cells held by qubots that cannot move: route around"
    )
    directive: Cell | None = Field(None, description="a step the schedule asks of it (granted)")
    lead: JointProblem | None = None
    refused: Annotated[str, Field(max_length=256)] | None = Field(None, description="why a proposal was refused")
    stamp_ns: Nanos = Field(default_factory=now_ns)


class TrafficDirective(Message):
    """The schedule asks an idle qubot to step to `cell` (granted to it), for `group`."""

    qubot: Id
    cell: Cell
    group: U64
    stamp_ns: Nanos = Field(default_factory=now_ns)


class TrafficHolder(Message):
    """One qubot's row in the schedule: what it holds and whom it waits for."""

    qubot: Id
    world: Annotated[str, Field(max_length=128)]
    boot_ns: Nanos
    report: U64
    cell: Cell
    granted: list[Cell] = Field(default_factory=list, max_length=MAX_GRANTED)
    status: HolderStatus
    waiting_for: Id | None = None
    wait_cell: Cell | None = None
    directive: Cell | None = None
    confirmed: bool = Field(True, description="false for a row restored from the ledger that has not reported since")


class TrafficTable(Message):
    """The whole schedule (`mainframe/traffic/table`; `?clear=<id>` frees a stopped qubot's cells first)."""

    holders: list[TrafficHolder] = Field(default_factory=list, max_length=100_000)
    counts: dict[str, int] = Field(default_factory=dict)
    cleared: Id | None = None
    stamp_ns: Nanos = Field(default_factory=now_ns)
