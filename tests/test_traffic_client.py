"""The qubot's side of the traffic protocol: the rules that keep the schedule's table true."""

from __future__ import annotations

from qubot_fleet.robot.traffic import TrafficClient, distances_avoiding
from qubot_fleet.traffic.protocol import Answer, Ask
from qubot_fleet.world.grid import parse_map

WORLD = parse_map("S...\n.##.\n...G\n", "small")


class Scripted:
    """A schedule stand-in that answers each ask with the next scripted answer (or None)."""

    def __init__(self, *answers: object) -> None:
        self.answers = list(answers)
        self.asks: list[Ask] = []

    def __call__(self, ask: Ask) -> Answer | None:
        self.asks.append(ask)
        make = self.answers.pop(0)
        return make(ask) if callable(make) else make  # type: ignore[return-value]


def grant(*cells):  # type: ignore[no-untyped-def]
    return lambda ask: Answer(ask.report.qubot, ask.report.report, granted=tuple(cells))


def test_only_the_latest_reply_grants_and_an_ask_voids_the_rest() -> None:
    send = Scripted(grant((0, 1)), None)
    c = TrafficClient("q01", 5, send, clock=lambda: 0)
    assert c.may_enter((0, 0), (0, 1), None) and c.granted == ((0, 1),)
    assert not c.may_enter((0, 0), (0, 1), None)  # no reply: no grant, even for the same cell
    assert c.granted == () and c.counts["no-reply"] == 1


def test_a_reply_to_another_ask_is_no_grant() -> None:
    stale = lambda ask: Answer("q01", ask.report.report - 1, granted=((0, 1),))  # noqa: E731
    other = lambda ask: Answer("q02", ask.report.report, granted=((0, 1),))  # noqa: E731
    c = TrafficClient("q01", 5, Scripted(stale, other), clock=lambda: 0)
    assert not c.may_enter((0, 0), (0, 1), None)
    assert not c.may_enter((0, 0), (0, 1), None)


def test_reports_are_numbered_across_asks_and_states_and_claim_unentered_grants() -> None:
    send = Scripted(grant((0, 1)))
    c = TrafficClient("q01", 5, send, clock=lambda: 0)
    first = c.state_view().report
    c.may_enter((0, 0), (0, 1), None)
    assert send.asks[0].report.report == first + 1
    view = c.state_view()
    assert view.report == first + 2 and view.granted == ((0, 1),)  # granted, not yet entered
    c.entered((0, 1))
    assert c.state_view().granted == ()


def test_a_wait_is_visible_with_its_holder_and_duration() -> None:
    now = [0]
    refused = lambda ask: Answer("q01", ask.report.report, blocked=(0, 1), blocked_by="q02", blocker="gone")  # noqa: E731
    c = TrafficClient("q01", 5, Scripted(refused, refused), clock=lambda: now[0])
    c.may_enter((0, 0), (0, 1), None)
    now[0] = 1_500_000_000
    c.may_enter((0, 0), (0, 1), None)
    view = c.state_view()
    assert view.waiting_for == "q02" and view.wait_cell == (0, 1) and view.waited_ms == 1500
    assert c.blocker_stopped() and "q02 (gone)" in c.blocked_reason()


def test_routes_around_walls_but_never_around_the_goal() -> None:
    plain = distances_avoiding(WORLD, (2, 3), set())
    around = distances_avoiding(WORLD, (2, 3), {(0, 3)})
    assert plain[(0, 0)] == 5 and around[(0, 0)] == 5  # the other way round is as long here
    assert around[(0, 3)] == float("inf") or around[(0, 3)] > plain[(0, 3)]
    assert distances_avoiding(WORLD, (2, 3), {(2, 3)})[(2, 3)] == 0
