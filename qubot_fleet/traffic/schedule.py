"""The traffic schedule: who holds which cell, who waits for whom, and what breaks a deadlock.

Why one schedule in the mainframe (docs/traffic.md argues it at length): an exclusive
cell reservation needs one place that says yes, as Open-RMF's traffic schedule is one
node; the mainframe already is the fleet's single authority with a ledger that outlives
restarts. The schedule never plans a route: qubots plan their own moves on their MQCU
and ask for the cells; the schedule only grants, refuses and, when qubots wait on each
other, names a group for a leader to search.

The rules, each enforced here:

* A cell is held by at most one qubot: the cell it stands on, the cells granted to it
  and not yet entered, and a cell reserved for it by a directive. A grant goes only to
  a cell nobody else holds, so two qubots never share a cell, never swap (each stands
  on the cell the other wants), and a follower enters a cell only after the previous
  holder's report shows it has left.
* Every ask is a report. A report releases the cells the qubot has left and the grants
  it no longer claims, but only grants made before the report (by report number), so a
  report written before a grant arrived cannot release it. An ask voids the grants of
  earlier replies: the reply is the whole truth of what the qubot may enter.
* A qubot whose token is gone keeps its cell and every grant it may have used; an
  operator's `clear` or its next incarnation's first report frees them.
* After a restart the schedule grants nothing until every qubot alive at the start has
  reported, or `recovery_ns` has passed (its rows come back from the ledger first).
* Waiting in a cycle is a deadlock, found at once; waiting on an idle qubot for
  `yield_after_ns` forms a group too (the idle one can step aside). The group's leader
  (the lowest id among its waiting members) gets the problem in its reply and proposes
  a joint move, which is checked against the table as it is then and becomes a
  directive per member that has to move.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace

from qubot_fleet.traffic.groups import MAX_STATIC, occupied_near, waiting_group, with_queues
from qubot_fleet.traffic.holders import Directive, Group, Holder, HolderView, Wait, status_of
from qubot_fleet.traffic.joint import refusal
from qubot_fleet.traffic.protocol import (
    MAX_GROUP,
    STOPPED,
    Answer,
    Ask,
    Member,
    Problem,
    Proposal,
    Report,
)
from qubot_fleet.world.grid import Cell, World

__all__ = ["HolderView", "TrafficSchedule"]

SECOND = 1_000_000_000


class TrafficSchedule:
    """The table of holds; every method takes `now` (ns) and returns values, never sends."""

    def __init__(
        self,
        world: World,
        *,
        lookahead: int = 2,
        yield_after_ns: int = SECOND // 2,
        lead_timeout_ns: int = 2 * SECOND,
        directive_ttl_ns: int = 5 * SECOND,
        recovery_ns: int = 3 * SECOND,
    ) -> None:
        self.world = world
        self.lookahead = max(1, lookahead)
        self.yield_after_ns = yield_after_ns
        self.lead_timeout_ns = lead_timeout_ns
        self.directive_ttl_ns = directive_ttl_ns
        self.recovery_ns = recovery_ns
        self._holders: dict[str, Holder] = {}
        self._owner: dict[Cell, str] = {}  # every held cell -> its holder
        self._reserved: dict[Cell, str] = {}  # directive targets -> the member they are for
        self._groups: dict[int, Group] = {}
        self._next_group = 1
        self._awaiting: set[str] = set()
        self._static_cache: dict[str, tuple[Cell, ...]] | None = None  # stopped qubots' cells
        self._recover_until = 0
        self.dirty = False  # rows changed since the node last saved them
        self.counts: dict[str, int] = {
            k: 0
            for k in (
                "asks",
                "granted",
                "denied",
                "stale",
                "ungranted-moves",
                "claims-in-conflict",
                "deadlocks",
                "yields",
                "proposals",
                "refused",
                "directives",
                "cleared",
            )
        }

    # -- restart ------------------------------------------------------------------------
    def restore(self, rows: Iterable[HolderView], alive: Iterable[str], now: int) -> None:
        """Rows from the ledger, before any report: held until their qubots speak again."""
        alive = set(alive)
        for row in rows:
            h = Holder(row.qubot, row.boot_ns, row.cell, row.report, {c: row.report for c in row.granted})
            h.alive, h.confirmed = row.qubot in alive, False
            self._holders[row.qubot] = h
            self._index(h, set())
        self._awaiting = alive
        self._recover_until = now + self.recovery_ns
        self._static_cache = None

    def ready(self, now: int) -> bool:
        return not self._awaiting or now >= self._recover_until

    # -- inputs -------------------------------------------------------------------------
    def report(self, rep: Report, now: int) -> bool:
        """A state (or the report half of an ask). False when it was stale."""
        h = self._holders.get(rep.qubot)
        if h is None:
            h = Holder(rep.qubot, rep.boot_ns, rep.cell, rep.report, {c: rep.report for c in rep.granted})
            self._holders[rep.qubot] = h
            self._index(h, set())
        elif rep.boot_ns != h.boot_ns and (rep.boot_ns > h.boot_ns or not h.confirmed):
            old = h.cells()  # a new incarnation starts from what it reports; the old one's holds go
            h.boot_ns, h.report, h.cell = rep.boot_ns, rep.report, rep.cell
            h.granted = {c: rep.report for c in rep.granted}
            h.wait = None
            self._drop_directive(h)
            self._index(h, old)
        elif rep.boot_ns != h.boot_ns or rep.report <= h.report:
            self.counts["stale"] += 1
            return False
        else:
            old = h.cells()
            if rep.cell != h.cell and rep.cell not in h.granted:
                self.counts["ungranted-moves"] += 1
            claim = set(rep.granted)
            h.granted = {c: r for c, r in h.granted.items() if (c in claim or r >= rep.report) and c != rep.cell}
            h.cell, h.report = rep.cell, rep.report
            self._index(h, old)
        if (h.status == "offline") != (rep.status == "offline") or not h.alive:
            self._static_cache = None
        h.status, h.moving, h.goal, h.alive, h.confirmed = rep.status, rep.moving, rep.goal, True, True
        if h.directive is not None and h.cell == h.directive.cell:
            self._drop_directive(h)
        self._awaiting.discard(rep.qubot)
        self.dirty = True
        return True

    def liveliness(self, qubot: str, alive: bool, now: int) -> None:
        """A qubot's token came or went. A gone qubot keeps its holds (it may stand in any)."""
        h = self._holders.get(qubot)
        if h is None:
            return
        h.alive = alive
        self._static_cache = None
        if not alive:
            h.wait, h.moving = None, False
            self._drop_directive(h)
            self._awaiting.discard(qubot)

    def clear(self, qubot: str) -> str | None:
        """An operator frees a stopped qubot's cells; the reason when refused."""
        h = self._holders.get(qubot)
        if h is None:
            return f"{qubot} holds no cells"
        if status_of(h) not in STOPPED:
            return f"{qubot} is alive and {status_of(h)}: only a stopped qubot's cells can be cleared"
        self._index_remove(h)
        self._drop_directive(h)
        del self._holders[qubot]
        self._static_cache = None
        self.counts["cleared"] += 1
        self.dirty = True
        return None

    def ask(self, ask: Ask, now: int) -> Answer:
        """A qubot's report and the cells it wants: the whole answer it may act on."""
        self.counts["asks"] += 1
        rep = ask.report
        fresh = self.report(rep, now)
        h = self._holders[rep.qubot]
        if not fresh or not self.ready(now):
            return Answer(rep.qubot, rep.report, ready=self.ready(now), static=self._static(h))
        refused = self._accept(h, ask.proposal, now) if ask.proposal is not None else None
        self._expire(now)
        want = (h.directive.cell,) if h.directive is not None else ask.want
        blocked = self._grant(h, want, now)
        answer = Answer(
            rep.qubot,
            rep.report,
            granted=tuple(h.granted),
            static=self._static(h),
            directive=h.directive.cell if h.directive is not None else None,
            refused=refused,
        )
        if blocked is None:
            return answer
        other = self._holders.get(blocked[1])
        lead = self._lead(h, now)
        return replace(
            answer,
            blocked=blocked[0],
            blocked_by=blocked[1],
            blocker=status_of(other) if other is not None else None,
            lead=lead,
        )

    # -- outputs ------------------------------------------------------------------------
    def directives(self, now: int) -> list[tuple[str, Cell, int]]:
        """(qubot, cell, group) of every directive in force, to send (again) to its qubot."""
        self._expire(now)
        return [(h.qubot, h.directive.cell, h.directive.group) for h in self._holders.values() if h.directive]

    def table(self) -> list[HolderView]:
        return [self._view(h) for h in sorted(self._holders.values(), key=lambda h: h.qubot)]

    def holder_of(self, cell: Cell) -> str | None:
        return self._owner.get(cell)

    # -- granting -----------------------------------------------------------------------
    def _grant(self, h: Holder, want: Iterable[Cell], now: int) -> tuple[Cell, str] | None:
        """Grant the longest free prefix of `want`; earlier replies' grants are void."""
        old = h.cells()
        h.granted = {}
        prev, blocked = h.cell, None
        for cell in list(want)[: self.lookahead]:
            if cell == prev:
                continue
            if not self.world.is_free(cell) or cell not in self.world.neighbours(prev):
                break
            other = self._other(cell, h.qubot)
            if other is not None:
                blocked = (cell, other)
                break
            h.granted[cell] = h.report
            prev = cell
        self._index(h, old)
        if blocked is None:
            h.wait = None
            self.counts["granted"] += len(h.granted)
        else:
            self.counts["denied"] += 1
            same = h.wait is not None and h.wait.cell == blocked[0] and h.wait.holder == blocked[1]
            h.wait = Wait(blocked[0], blocked[1], h.wait.since_ns if same and h.wait else now)
        return blocked

    def _other(self, cell: Cell, me: str) -> str | None:
        owner = self._owner.get(cell)
        if owner is not None and owner != me:
            return owner
        reserved = self._reserved.get(cell)
        return reserved if reserved is not None and reserved != me else None

    # -- groups and joint moves -----------------------------------------------------------
    def _lead(self, h: Holder, now: int) -> Problem | None:
        """The problem for `h` to search, if `h` leads a group that needs one now."""
        found = waiting_group(h, self._holders, now, self.yield_after_ns)
        if found is None:
            return None
        members, deadlocked = found
        if deadlocked:
            members = with_queues(members, self._holders, self.world, self._owner, self._reserved)
        if h not in members:
            return None  # h waits behind a cycle that can move without it
        members = members[:MAX_GROUP]
        waiting = [m.qubot for m in members if m.wait is not None]
        if not waiting or min(waiting) != h.qubot:
            return None
        names = {m.qubot for m in members}
        if any(g.until_ns > now and names & {x.qubot for x in g.members} for g in self._groups.values()):
            return None  # a problem for these qubots is out already
        ordered = sorted(members, key=lambda m: m.qubot)
        group = Group(
            self._next_group,
            h.qubot,
            tuple(Member(m.qubot, m.cell, m.goal if status_of(m) != "idle" else None) for m in ordered),
            deadlocked,
            now + self.lead_timeout_ns,
        )
        self._next_group += 1
        self._groups[group.group] = group
        self.counts["deadlocks" if deadlocked else "yields"] += 1
        near = occupied_near(self._owner, self._reserved, names, group.members)
        return Problem(group.group, group.members, near, deadlocked)

    def _accept(self, h: Holder, p: Proposal | None, now: int) -> str | None:
        """Check a leader's joint move against the table now; directives if it holds."""
        if p is None:
            return None
        self.counts["proposals"] += 1
        refusal = self._check(h, p, now)
        if refusal is not None:
            self.counts["refused"] += 1
            return refusal
        group = self._groups.pop(p.group)
        for member, target in zip(group.members, p.cells):
            m = self._holders[member.qubot]
            if target != m.cell:
                self._drop_directive(m)
                m.directive = Directive(target, group.group, now + self.directive_ttl_ns)
                self._reserved[target] = m.qubot
                self.counts["directives"] += 1
        self.dirty = True
        return None

    def _check(self, h: Holder, p: Proposal, now: int) -> str | None:
        group = self._groups.get(p.group)
        if group is None or group.until_ns < now:
            return f"group {p.group} is not open"
        if group.leader != h.qubot:
            return f"group {p.group} is led by {group.leader}"
        if len(p.cells) != len(group.members):
            return f"group {p.group} has {len(group.members)} members, the proposal {len(p.cells)} cells"
        for member in group.members:
            m = self._holders.get(member.qubot)
            if m is None or not m.alive or m.cell != member.cell:
                return f"{member.qubot} has moved since the problem was set"
        names = {m.qubot for m in group.members}
        occupied = {c for c, q in self._owner.items() if q not in names}
        occupied |= {c for c, q in self._reserved.items() if q not in names}
        members = [(m.cell, m.goal) for m in group.members]
        return refusal(self.world, members, occupied, list(p.cells), deadlocked=group.deadlocked)

    # -- bookkeeping ----------------------------------------------------------------------
    def _expire(self, now: int) -> None:
        for g in [g for g in self._groups.values() if g.until_ns < now]:
            del self._groups[g.group]
        for qubot in [q for q in self._reserved.values()]:
            h = self._holders.get(qubot)
            if h is not None and h.directive is not None and h.directive.until_ns < now:
                self._drop_directive(h)

    def _drop_directive(self, h: Holder) -> None:
        if h.directive is not None:
            if self._reserved.get(h.directive.cell) == h.qubot:
                del self._reserved[h.directive.cell]
            h.directive = None

    def _index(self, h: Holder, old: set[Cell]) -> None:
        new = h.cells()
        for cell in old - new:
            if self._owner.get(cell) == h.qubot:
                del self._owner[cell]
        for cell in new - old:
            owner = self._owner.setdefault(cell, h.qubot)
            if owner != h.qubot:
                self.counts["claims-in-conflict"] += 1
        self.dirty = True

    def _index_remove(self, h: Holder) -> None:
        for cell in h.cells():
            if self._owner.get(cell) == h.qubot:
                del self._owner[cell]

    def _stopped(self) -> Iterator[Holder]:
        return (h for h in self._holders.values() if status_of(h) in STOPPED)

    def _static(self, me: Holder) -> tuple[Cell, ...]:
        """Cells of stopped qubots (never `me`'s own), cached until a holder stops or starts."""
        if self._static_cache is None:
            self._static_cache = {h.qubot: tuple(sorted(h.cells())) for h in self._stopped()}
        cells = sorted({c for q, held in self._static_cache.items() if q != me.qubot for c in held})
        return tuple(cells[:MAX_STATIC])

    def _view(self, h: Holder) -> HolderView:
        return HolderView(
            h.qubot,
            h.boot_ns,
            h.report,
            h.cell,
            tuple(h.granted),
            status_of(h),
            h.wait.holder if h.wait else None,
            h.wait.cell if h.wait else None,
            h.directive.cell if h.directive else None,
            h.confirmed,
        )
