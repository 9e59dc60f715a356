"""A qubot's side of the traffic schedule: it asks before every step and enters only what
the latest reply granted (docs/traffic.md).

Why the client is pure: the rules a qubot keeps (an ask voids earlier grants, a lost
reply grants nothing, a stale reply is ignored, a directive is obeyed only when idle or
asked for) are what make the schedule's table true, and they can be tested without a
network. The node hands in `send` (one query to the schedule, None on no reply) and a
clock; nothing here knows zenoh.

Every ask and every state is a report, numbered up from 0 in one incarnation, so the
schedule can tell a newer report from an older one whatever order they arrive in.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from qubot_fleet.traffic.protocol import STOPPED, Answer, Ask, Problem, Proposal, Report
from qubot_fleet.world.grid import Cell, World

if TYPE_CHECKING:
    from qubot_fleet.robot.mqcu import Qubot

__all__ = ["Detours", "Patience", "TrafficClient", "TrafficView", "distances_avoiding", "joint_solver"]

REROUTE_S = 2.0  # waiting this long on a qubot that is not moving: route around its cell ...
DETOUR_S = 10.0  # ... for this long (a detour that forgets its wall halfway turns back into it)

Send = Callable[[Ask], Answer | None]
Solver = Callable[[Problem], Proposal | None]


@dataclass(frozen=True)
class TrafficView:
    """What the qubot's state says of its traffic: the fields of the wire's TrafficView."""

    report: int
    granted: tuple[Cell, ...]
    waiting_for: str | None
    wait_cell: Cell | None
    waited_ms: int


class TrafficClient:
    """The grants one qubot holds, and the asks that get them."""

    def __init__(self, qubot_id: str, boot_ns: int, send: Send, clock: Callable[[], int]) -> None:
        self.qubot_id = qubot_id
        self.boot_ns = boot_ns
        self._send = send
        self._clock = clock
        self.solver: Solver | None = None  # set by a qubot that can search joint moves
        self._report = 0
        self.granted: tuple[Cell, ...] = ()
        self.static: frozenset[Cell] = frozenset()
        self.directive: Cell | None = None
        self.last: Answer | None = None
        self._wait_since: int | None = None
        self.counts: dict[str, int] = {
            k: 0 for k in ("asks", "no-reply", "granted", "denied", "not-ready", "led", "proposed", "refused")
        }

    # -- reports ------------------------------------------------------------------------
    def _next(self) -> int:
        self._report += 1
        return self._report

    def state_view(self) -> TrafficView:
        """The traffic view for the next state message (itself a report: numbered)."""
        ans = self.last
        waiting = ans is not None and ans.blocked is not None
        waited = 0
        if waiting and self._wait_since is not None:
            waited = max(0, (self._clock() - self._wait_since) // 1_000_000)
        return TrafficView(
            self._next(),
            self.granted,
            ans.blocked_by if waiting and ans is not None else None,
            ans.blocked if waiting and ans is not None else None,
            int(waited),
        )

    def report(self, cell: Cell, status: str, goal: Cell | None, moving: bool) -> Report:
        return Report(self.qubot_id, self.boot_ns, self._next(), cell, self.granted, status, goal, moving)

    # -- asking -------------------------------------------------------------------------
    def may_enter(self, cell: Cell, target: Cell, goal: Cell | None) -> bool:
        """Ask for `target` (a neighbour of `cell`); True only if this reply grants it."""
        ans = self.ask(cell, (target,), goal)
        if ans is not None and ans.lead is not None:
            ans = self._lead(cell, target, goal, ans.lead) or ans
        return ans is not None and target in ans.granted

    def ask(
        self, cell: Cell, want: Sequence[Cell], goal: Cell | None, proposal: Proposal | None = None
    ) -> Answer | None:
        self.granted = ()  # an ask voids every earlier grant, whatever the reply
        rep = self.report(cell, "busy", goal, True)
        self.counts["asks"] += 1
        ans = self._send(Ask(rep, tuple(want), proposal))
        if ans is None or ans.qubot != self.qubot_id or ans.report != rep.report:
            self.counts["no-reply"] += 1
            return None
        self._apply(ans)
        return ans

    def _apply(self, ans: Answer) -> None:
        self.last = ans
        self.granted = ans.granted
        self.static = frozenset(ans.static)
        self.directive = ans.directive
        if not ans.ready:
            self.counts["not-ready"] += 1
        if ans.blocked is None:
            self._wait_since = None
            self.counts["granted"] += len(ans.granted)
        else:
            self.counts["denied"] += 1
            if self._wait_since is None:
                self._wait_since = self._clock()
        if ans.refused is not None:
            self.counts["refused"] += 1

    def _lead(self, cell: Cell, target: Cell, goal: Cell | None, problem: Problem) -> Answer | None:
        """This qubot leads a group: search the joint moves, propose the best, ask again."""
        self.counts["led"] += 1
        if self.solver is None:
            return None
        proposal = self.solver(problem)
        if proposal is None:
            return None
        self.counts["proposed"] += 1
        me = next(i for i, m in enumerate(problem.members) if m.qubot == self.qubot_id)
        mine = proposal.cells[me]
        return self.ask(cell, (mine,) if mine != cell else (target,), goal, proposal)

    def offer(self, cell: Cell) -> None:
        """A directive pushed by the schedule (only acted on while idle)."""
        self.directive = cell

    def entered(self, cell: Cell) -> None:
        self.granted = tuple(c for c in self.granted if c != cell)
        if self.directive == cell:
            self.directive = None

    # -- views --------------------------------------------------------------------------
    @property
    def waiting(self) -> bool:
        return self.last is not None and self.last.blocked is not None

    def blocked_reason(self) -> str:
        ans = self.last
        if ans is None:
            return "no reply from the traffic schedule"
        if not ans.ready:
            return "the traffic schedule is rebuilding after a restart"
        if ans.blocked is None:
            return "no grant"
        who = f" held by {ans.blocked_by} ({ans.blocker})" if ans.blocked_by else ""
        return f"{list(ans.blocked)}{who}"

    def blocker_stopped(self) -> bool:
        return self.last is not None and self.last.blocker in STOPPED


class Patience:
    """Ticks since a task last made progress; a bound turns waiting into failing.

    What counts as progress is the task's to say (navigate: a cell closer to its goal than
    it has ever been), so neither waiting in place nor stepping back and forth on a
    schedule's directives can go on forever."""

    def __init__(self, ticks: int) -> None:
        self.limit = max(1, ticks)
        self.stalled = 0

    def progress(self) -> None:
        self.stalled = 0

    def stall(self) -> bool:
        """One more tick without progress; True once the bound is reached."""
        self.stalled += 1
        return self.stalled >= self.limit


class Detours:
    """The cells a moving task routes around: those of stopped qubots (the schedule names
    them), and for DETOUR_S the cell of a qubot that has not moved for REROUTE_S while this
    one waited for it. One per task; `walls` is asked once a tick."""

    def __init__(self, tick_hz: float) -> None:
        self._reroute_ticks = max(1, round(REROUTE_S * tick_hz))
        self._detour_ticks = round(DETOUR_S * tick_hz)
        self._ticks = 0
        self._until: dict[Cell, int] = {}  # parked qubots' cells routed around, until this tick

    def walls(self, traffic: TrafficClient, waited_ticks: int) -> frozenset[Cell]:
        """This tick's walls; `waited_ticks`: ticks in a row the schedule refused a step."""
        self._ticks += 1
        last = traffic.last
        if (
            last is not None
            and last.blocked is not None
            and last.blocker in ("idle", "busy")
            and waited_ticks >= self._reroute_ticks
        ):
            self._until[last.blocked] = self._ticks + self._detour_ticks
        self._until = {c: until for c, until in self._until.items() if until > self._ticks}
        return frozenset(traffic.static) | frozenset(self._until)

    @property
    def reroute_ticks(self) -> int:
        return self._reroute_ticks


def distances_avoiding(world: World, goal: Cell, walls: Collection[Cell]) -> np.ndarray:
    """BFS distances to `goal` with `walls` as extra obstacles (inf where unreachable).

    The qubot routes around cells held by stopped qubots this way; the goal itself is
    never a wall (a goal held by another is waited for, not avoided)."""
    return world.distances_to(goal, avoid=frozenset(walls) - {goal})


def joint_solver(robot: Qubot) -> Solver:
    """A leader that searches its group's joint moves on its own decision QCU: Dürr–Høyer
    where Grover pays, a classical scan below the crossover (robot.joint_search)."""
    from qubot_fleet.robot.joint_search import choose_joint_move

    def solve(problem: Problem) -> Proposal | None:
        members = [(m.cell, m.goal) for m in problem.members]
        try:
            choice = choose_joint_move(
                robot.mqcu.decision,
                robot.world,
                members,
                set(problem.occupied),
                robot.task_rng,
                deadlocked=problem.deadlocked,
            )
        except ValueError:  # no legal joint move: the group waits, and the schedule asks again
            return None
        if not choice.valid:
            return None
        return Proposal(problem.group, choice.cells, choice.method, choice.oracle_queries, choice.classical_queries)

    return solve
