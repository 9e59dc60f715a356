"""The traffic schedule's rules, one at a time, on the pure core (no network, `now` passed in)."""

from __future__ import annotations

import pytest

from qubot_fleet.traffic.joint import execution_order, refusal
from qubot_fleet.traffic.protocol import Ask, Member, Problem, Proposal, Report
from qubot_fleet.traffic.schedule import SECOND, TrafficSchedule
from qubot_fleet.world.grid import Cell, parse_map

# a corridor one cell wide between two rooms
MAP = """\
S.....
.####.
.....G
"""


@pytest.fixture
def world():  # type: ignore[no-untyped-def]
    return parse_map(MAP, "corridor")


class Qubot:
    """A scripted qubot: its incarnation, its report counter, where it stands."""

    def __init__(self, sched: TrafficSchedule, name: str, cell: Cell, boot: int = 1) -> None:
        self.s, self.name, self.cell, self.boot, self.n = sched, name, cell, boot, 0
        self.granted: tuple[Cell, ...] = ()
        self.state(0)

    def report(self, status: str = "busy") -> Report:
        self.n += 1
        return Report(self.name, self.boot, self.n, self.cell, self.granted, status, None, status == "busy")

    def state(self, now: int, status: str = "idle") -> bool:
        return self.s.report(self.report(status), now)

    def ask(self, want: Cell, now: int, proposal: Proposal | None = None):  # type: ignore[no-untyped-def]
        ans = self.s.ask(Ask(self.report(), (want,), proposal), now)
        self.granted = ans.granted
        return ans

    def step(self, cell: Cell, now: int) -> None:
        assert cell in self.granted, f"{self.name} stepping into {cell} without a grant"
        self.cell, self.granted = cell, ()
        self.state(now, "busy")


def test_a_cell_is_granted_to_one_qubot_only(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a, b = Qubot(s, "q01", (0, 0)), Qubot(s, "q02", (0, 2))
    assert a.ask((0, 1), 1).granted == ((0, 1),)
    ans = b.ask((0, 1), 2)
    assert ans.granted == () and ans.blocked == (0, 1) and ans.blocked_by == "q01"
    assert s.holder_of((0, 1)) == "q01"


def test_no_swap_and_the_cycle_is_a_deadlock_led_by_the_lowest_id(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a, b = Qubot(s, "q02", (0, 1)), Qubot(s, "q01", (0, 2))
    first = a.ask((0, 2), 1)
    second = b.ask((0, 1), 2)
    assert first.granted == () and second.granted == ()
    assert first.lead is None  # q02 asked first, before the cycle closed
    assert second.lead is not None and second.lead.deadlocked
    assert [m.qubot for m in second.lead.members] == ["q01", "q02"]
    assert s.counts["deadlocks"] == 1


def test_a_follower_enters_only_after_the_holder_reported_leaving(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    lead, follower = Qubot(s, "q01", (0, 2)), Qubot(s, "q02", (0, 1))
    assert lead.ask((0, 3), 1).granted == ((0, 3),)
    lead.cell = (0, 3)  # it has moved, but its report has not arrived yet
    assert follower.ask((0, 2), 2).granted == ()
    lead.granted = ()
    lead.state(3, "busy")
    assert follower.ask((0, 2), 4).granted == ((0, 2),)


def test_a_report_written_before_a_grant_cannot_release_it(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a, b = Qubot(s, "q01", (0, 0)), Qubot(s, "q02", (2, 0))
    old = a.report("busy")  # written now, delivered after the grant below
    assert a.ask((0, 1), 1).granted == ((0, 1),)
    assert not s.report(old, 2)  # older than the ask: stale, changes nothing
    assert b.ask((1, 0), 3).granted == ((1, 0),)  # unrelated cell, still fine
    assert s.holder_of((0, 1)) == "q01"


def test_a_lost_reply_holds_the_cell_until_the_next_ask_voids_it(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a, b = Qubot(s, "q01", (0, 0)), Qubot(s, "q02", (0, 2))
    s.ask(Ask(a.report(), ((0, 1),)), 1)  # the reply never reaches q01: it holds no grant
    assert b.ask((0, 1), 2).granted == ()  # but the schedule keeps the cell for q01
    a.state(3, "idle")  # its next report claims nothing: released
    assert b.ask((0, 1), 4).granted == ((0, 1),)


def test_a_gone_qubot_keeps_its_cells_until_cleared(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a, b = Qubot(s, "q01", (0, 1)), Qubot(s, "q02", (0, 2))
    assert a.ask((0, 0), 1).granted == ((0, 0),)
    s.liveliness("q01", False, 2)  # killed: it may stand on (0, 1) or (0, 0)
    ans = b.ask((0, 1), 3)
    assert ans.blocked_by == "q01" and ans.blocker == "gone"
    assert set(ans.static) == {(0, 0), (0, 1)}
    assert s.clear("q02") is not None  # an alive qubot is never cleared
    assert s.clear("q01") is None
    assert b.ask((0, 1), 4).granted == ((0, 1),)


def test_a_new_incarnation_replaces_the_old_holds(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a = Qubot(s, "q01", (0, 1))
    assert a.ask((0, 2), 1).granted == ((0, 2),)
    s.liveliness("q01", False, 2)
    reborn = Qubot(s, "q01", (0, 1), boot=5)  # resumed from its position file
    assert reborn.cell == (0, 1)
    assert s.holder_of((0, 2)) is None and s.holder_of((0, 1)) == "q01"


def test_after_a_restart_nothing_is_granted_until_the_live_qubots_report(world) -> None:  # type: ignore[no-untyped-def]
    first = TrafficSchedule(world)
    a, b = Qubot(first, "q01", (0, 1)), Qubot(first, "q02", (2, 5))
    a.ask((0, 2), 1)
    rows = first.table()
    s = TrafficSchedule(world, recovery_ns=3 * SECOND)
    s.restore(rows, alive={"q01", "q02"}, now=10)
    b.s = s
    assert not s.ready(11) and b.ask((1, 5), 11).granted == ()
    assert s.holder_of((0, 2)) == "q01"  # restored, not yet confirmed
    a.s = s
    a.state(12, "busy")
    assert s.ready(13) and b.ask((1, 5), 13).granted == ((1, 5),)
    lone = TrafficSchedule(world, recovery_ns=3 * SECOND)
    lone.restore(rows, alive={"q01"}, now=0)
    assert not lone.ready(SECOND) and lone.ready(3 * SECOND)  # bounded by recovery_ns


def test_a_valid_proposal_becomes_directives_and_a_bad_one_is_refused(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    a, b = Qubot(s, "q01", (0, 1)), Qubot(s, "q02", (0, 2))
    b.ask((0, 1), 1)
    lead = a.ask((0, 2), 2).lead
    assert lead is not None and lead.deadlocked
    swap = Proposal(lead.group, ((0, 2), (0, 1)), "classical")
    assert "swap" in (a.ask((0, 2), 3, swap).refused or "")
    lead = a.ask((0, 2), 3 * SECOND).lead  # the refused group expired; a fresh one
    assert lead is not None
    back = Proposal(lead.group, ((0, 0), (0, 2)), "classical")  # q01 backs off, q02 waits
    ans = a.ask((0, 0), 3 * SECOND + 1, back)
    assert ans.refused is None and ans.directive == (0, 0) and ans.granted == ((0, 0),)
    assert s.counts["directives"] == 1


def test_waiting_on_an_idle_qubot_forms_a_yield_group_after_a_while(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world, yield_after_ns=SECOND)
    parked = Qubot(s, "q09", (0, 3))
    mover = Qubot(s, "q01", (0, 2))
    assert mover.ask((0, 3), 1).lead is None
    ans = mover.ask((0, 3), 2 * SECOND)
    assert ans.blocker == "idle" and ans.lead is not None and not ans.lead.deadlocked
    goals = {m.qubot: m.goal for m in ans.lead.members}
    assert goals["q09"] is None  # an idle member is content anywhere
    assert parked.cell == (0, 3)


def test_joint_move_rules_as_the_schedule_checks_them(world) -> None:  # type: ignore[no-untyped-def]
    members = [((0, 1), (0, 5)), ((0, 2), (0, 0))]

    def why(targets, occupied=(), deadlocked=False):  # type: ignore[no-untyped-def]
        return refusal(world, members, set(occupied), targets, deadlocked=deadlocked)

    assert why([(0, 2), (0, 1)]) is not None  # a swap
    assert why([(0, 2), (0, 3)]) is None  # a follow: the front one first
    assert why([(0, 2), (0, 3)], occupied={(0, 3)}) is not None  # held outside the group
    assert why([(1, 1), (0, 2)]) is not None  # a wall
    assert why([(0, 1), (0, 2)], deadlocked=True) is not None  # waiting together is the deadlock
    assert why([(0, 1), (0, 2)]) is None
    assert execution_order([(0, 1), (0, 2)], [(0, 2), (0, 3)]) == (1, 0)
    ring = [(0, 0), (0, 1), (1, 1), (1, 0)]
    with pytest.raises(ValueError):
        execution_order(ring, ring[1:] + ring[:1])  # a rotation cannot be done


def test_a_problem_names_cells_held_near_the_group(world) -> None:  # type: ignore[no-untyped-def]
    s = TrafficSchedule(world)
    Qubot(s, "q05", (0, 4))
    a, b = Qubot(s, "q01", (0, 1)), Qubot(s, "q02", (0, 2))
    b.ask((0, 1), 1)
    lead = a.ask((0, 2), 2).lead
    assert isinstance(lead, Problem)
    assert (0, 4) in lead.occupied and all(isinstance(m, Member) for m in lead.members)
