"""The dispatcher's rules, driven by events with a fake clock; no network, no disk."""

from __future__ import annotations

import pytest

from qubot_fleet.contract.messages import Ack, Bid, QubotState, TaskEvent, TaskRequest
from qubot_fleet.dispatch.actions import Note, PublishRecord, QueryBids, SendAssignment
from qubot_fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig, RequestConflict, UnknownTask
from qubot_fleet.tasks.params import NavigateParams

MS = 1_000_000
T0 = 1_700_000_000_000_000_000


def req(rid: str, goal=(1, 1), priority: int = 5, qubot: str | None = None) -> TaskRequest:
    return TaskRequest(request_id=rid, kind="navigate", params={"goal": list(goal)}, priority=priority, qubot=qubot)


def of(actions, kind):
    return [a for a in actions if isinstance(a, kind)]


class Harness:
    """Plays the node: keeps time, answers auctions and assignments as told."""

    def __init__(self, **cfg) -> None:
        self.d = Dispatcher(DispatcherConfig(**cfg))
        self.now = T0
        self.published: list = []
        self.auctions: list[QueryBids] = []
        self.sends: list[SendAssignment] = []

    def take(self, actions):
        for a in actions:
            if isinstance(a, PublishRecord):
                self.published.append(a.record)
            elif isinstance(a, QueryBids):
                self.auctions.append(a)
            elif isinstance(a, SendAssignment):
                self.sends.append(a)
        return actions

    def step(self, ms: int = 10):
        self.now += ms * MS
        return self.take(self.d.tick(self.now))

    def submit(self, r: TaskRequest):
        rec, created, actions = self.d.submit(r, self.now)
        self.take(actions)
        return rec, created

    def appear(self, *ids: str):
        for q in ids:
            self.take(self.d.qubot_appeared(q, self.now))

    def bids(self, costs: dict[str, float | None], declined_reason: str = "busy"):
        """Each qubot named bids `costs[q]` on every task of the round it was asked for."""
        auction = self.auctions.pop(0)
        asked = dict(auction.asks)
        bids = [
            Bid(
                task_id=t,
                qubot=q,
                cost=c,
                declined=c is None,
                reason=None if c is not None else declined_reason,
            )
            for q, c in costs.items()
            for t in asked.get(q, tuple(x.task_id for x in auction.tasks))
        ]
        self.now += 200 * MS
        return self.take(self.d.bids_collected(auction.auction, bids, self.now))

    def ack(self, send: SendAssignment, accepted: bool = True, reason: str | None = None, duplicate: bool = False):
        a = send.assignment
        ack = Ack(
            task_id=a.task.task_id,
            qubot=send.qubot,
            attempt=a.attempt,
            accepted=accepted,
            reason=reason,
            duplicate=duplicate,
        )
        return self.take(self.d.assign_result(send.qubot, a, ack, None, self.now))

    def event(self, task_id: str, qubot: str, attempt: int, event: str, seq: int = 0, **kw):
        ev = TaskEvent(task_id=task_id, qubot=qubot, attempt=attempt, event=event, seq=seq, stamp_ns=self.now, **kw)
        return self.take(self.d.task_event(ev, self.now))


def test_submit_queues_and_repeated_request_id_returns_the_same_task() -> None:
    h = Harness()
    rec, created = h.submit(req("r1"))
    assert created and rec.state == "queued" and rec.history[0].state == "queued"
    again, created2 = h.submit(req("r1"))
    assert not created2 and again.task_id == rec.task_id and again.params == NavigateParams(goal=(1, 1))
    assert len(h.d.tasks) == 1 and len(h.published) == 1


def test_reused_request_id_with_another_body_is_an_error_naming_both() -> None:
    """Finding 4: it silently returned the old task."""
    h = Harness()
    rec, _ = h.submit(req("r1"))
    for other in (req("r1", goal=(5, 5)), req("r1", priority=7), req("r1", qubot="q01")):
        with pytest.raises(RequestConflict) as err:
            h.submit(other)
        assert rec.task_id in str(err.value) and "another task" in str(err.value)
    assert len(h.d.tasks) == 1 and len(h.published) == 1


def test_lowest_cost_wins_and_ties_go_to_lowest_id() -> None:
    h = Harness()
    h.appear("q03", "q01", "q02")
    rec, _ = h.submit(req("r1"))
    assert len(h.auctions) == 1 and h.auctions[0].qubots == ("q01", "q02", "q03")
    h.bids({"q03": 2.0, "q02": 2.0, "q01": 7.5})
    assert h.d.get(rec.task_id).state == "assigned" and h.d.get(rec.task_id).qubot == "q02"
    assert h.d.get(rec.task_id).attempts == 1
    assert h.sends[-1].qubot == "q02" and h.sends[-1].assignment.attempt == 1 and h.sends[-1].assignment.op == "run"


def test_assignment_is_retried_until_acknowledged() -> None:
    h = Harness(assign_retry_s=0.5)
    h.appear("q01")
    rec, _ = h.submit(req("r1"))
    h.bids({"q01": 1.0})
    first = h.sends[-1]
    h.take(h.d.assign_result("q01", first.assignment, None, "no reply", h.now))
    h.step(100)
    assert len(h.sends) == 1  # not before the retry interval
    h.step(500)
    assert len(h.sends) == 2 and h.sends[-1].assignment.attempt == first.assignment.attempt
    h.ack(h.sends[-1], duplicate=True)
    h.step(2000)
    assert len(h.sends) == 2  # acknowledged: no more sends
    assert h.d.get(rec.task_id).state == "assigned"


def test_priority_then_fifo() -> None:
    h = Harness()
    low, _ = h.submit(req("low", priority=1))
    mid1, _ = h.submit(req("mid1", priority=5))
    high, _ = h.submit(req("high", priority=9))
    mid2, _ = h.submit(req("mid2", priority=5))
    assert not h.auctions  # no qubot yet
    h.appear("q01")
    order = []
    for _ in range(4):
        task_id = h.auctions[0].tasks[0].task_id
        order.append(task_id)
        h.bids({"q01": 1.0})
        h.ack(h.sends[-1])
        attempt = h.d.get(task_id).attempts
        h.event(task_id, "q01", attempt, "started")
        h.event(task_id, "q01", attempt, "completed", result={"moves": 1})
    assert order == [high.task_id, mid1.task_id, mid2.task_id, low.task_id]
    assert all(h.d.get(t).state == "completed" for t in order)


def test_pinned_task_waits_for_its_qubot_and_does_not_block_others() -> None:
    h = Harness()
    h.appear("q01")
    pinned, _ = h.submit(req("p", priority=9, qubot="q02"))
    free, _ = h.submit(req("f", priority=1))
    assert [a.tasks[0].task_id for a in h.auctions] == [free.task_id]
    h.bids({"q01": 1.0})
    h.appear("q02")
    assert h.auctions[-1].tasks[0].task_id == pinned.task_id and h.auctions[-1].qubots == ("q02",)
    h.bids({"q02": 3.0, "q01": 0.5})  # a bid from another qubot never wins a pinned task
    assert h.d.get(pinned.task_id).qubot == "q02"


def test_no_bidder_waits_and_rebids() -> None:
    h = Harness(rebid_s=0.5)
    h.appear("q01")
    rec, _ = h.submit(req("r1"))
    h.bids({"q01": None})
    assert h.d.get(rec.task_id).state == "queued"
    h.step(100)
    assert not h.auctions
    h.step(500)
    assert len(h.auctions) == 1
    h.bids({"q01": 2.0})
    assert h.d.get(rec.task_id).state == "assigned"


def test_everyone_declining_for_good_fails_the_task_with_reasons() -> None:
    h = Harness(rebid_s=0.1, hard_decline_limit=3, unplaceable_s=2.0)
    h.appear("q01", "q02")
    rec, _ = h.submit(req("r1", goal=(0, 0)))
    for _ in range(3):
        h.bids({"q01": None, "q02": None}, declined_reason="goal blocked")
        h.step(200)
    assert h.d.get(rec.task_id).state == "queued"  # three auctions, but within 2 s
    h.step(1500)
    while h.d.get(rec.task_id).state == "queued":
        h.bids({"q01": None, "q02": None}, declined_reason="goal blocked")
        h.step(200)
    r = h.d.get(rec.task_id)
    assert h.now - rec.created_ns >= 2_000_000_000
    assert r.state == "failed" and "q01: goal blocked" in r.error and "q02: goal blocked" in r.error


def test_events_drive_states_and_stale_events_are_ignored() -> None:
    h = Harness()
    h.appear("q01", "q02")
    rec, _ = h.submit(req("r1"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    tid = rec.task_id
    h.event(tid, "q01", 1, "accepted")
    assert h.d.get(tid).state == "assigned"
    h.event(tid, "q02", 1, "completed")  # not the holder
    h.event(tid, "q01", 0, "completed")  # wrong attempt
    assert h.d.get(tid).state == "assigned" and h.d.stats["stale-event"] == 2
    h.event(tid, "q01", 1, "started")
    assert h.d.get(tid).state == "underway"
    h.event(tid, "q01", 1, "completed", result={"cell": [1, 1], "moves": 4})
    r = h.d.get(tid)
    assert r.state == "completed" and r.result["moves"] == 4
    assert [s.state for s in r.history] == ["queued", "assigned", "underway", "completed"]
    h.event(tid, "q01", 1, "failed")  # after the end
    assert h.d.get(tid).state == "completed" and h.d.stats["stale-event"] == 3


def test_liveliness_loss_requeues_then_fails_past_max_attempts() -> None:
    h = Harness(max_attempts=2)
    h.appear("q01", "q02")
    rec, _ = h.submit(req("r1"))
    tid = rec.task_id
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    h.event(tid, "q01", 1, "started")
    h.take(h.d.qubot_vanished("q01", h.now))
    r = h.d.get(tid)
    assert r.state == "queued" and r.qubot is None and r.attempts == 1
    assert "q01 lost" in r.history[-1].note
    h.bids({"q02": 4.0})
    assert h.d.get(tid).attempts == 2 and h.sends[-1].assignment.attempt == 2
    h.event(
        tid, "q01", 1, "failed"
    )  # the lost attempt's late failure is stale (a late completion is not: see test_faults_late_completion)
    assert h.d.get(tid).state == "assigned"
    h.take(h.d.qubot_vanished("q02", h.now))
    r = h.d.get(tid)
    assert r.state == "failed" and "q02 lost" in r.error and "2 of 2" in r.error


def test_refused_assignment_requeues() -> None:
    h = Harness(rebid_s=0.1)
    h.appear("q01")
    rec, _ = h.submit(req("r1"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1], accepted=False, reason="busy")
    r = h.d.get(rec.task_id)
    assert r.state == "queued" and "refused: busy" in r.history[-1].note


def test_cancel_queued_and_underway() -> None:
    h = Harness()
    queued, _ = h.submit(req("a"))
    rec, actions = h.d.cancel(queued.task_id, h.now)
    h.take(actions)
    assert rec.state == "canceled" and not h.sends
    h.appear("q01")
    busy, _ = h.submit(req("b"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    h.event(busy.task_id, "q01", 1, "started")
    rec, actions = h.d.cancel(busy.task_id, h.now)
    h.take(actions)
    assert rec.state == "canceled"
    cancel = h.sends[-1]
    assert cancel.qubot == "q01" and cancel.assignment.op == "cancel" and cancel.assignment.attempt == 1
    h.take(h.d.assign_result("q01", cancel.assignment, None, "timeout", h.now))
    h.step(600)
    assert h.sends[-1].assignment.op == "cancel" and len([s for s in h.sends if s.assignment.op == "cancel"]) == 2
    h.ack(h.sends[-1])
    h.event(busy.task_id, "q01", 1, "canceled")
    assert h.d.get(busy.task_id).state == "canceled" and h.d.stats["stale-event"] == 0  # a confirmation
    again, actions = h.d.cancel(busy.task_id, h.now)  # final: nothing more happens
    assert again.state == "canceled" and not actions
    with pytest.raises(UnknownTask):
        h.d.cancel("t9999", h.now)


def test_cancel_during_an_auction_ignores_its_bids() -> None:
    h = Harness()
    h.appear("q01")
    rec, _ = h.submit(req("a"))
    h.take(h.d.cancel(rec.task_id, h.now)[1])
    h.bids({"q01": 1.0})
    assert h.d.get(rec.task_id).state == "canceled" and not h.sends


def test_busy_qubot_is_not_awarded_a_second_task() -> None:
    h = Harness()
    h.appear("q01")
    a, _ = h.submit(req("a"))
    b, _ = h.submit(req("b"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    assert not h.auctions  # the only qubot is held
    idle = QubotState(id="q01", seq=3, stamp_ns=h.now, cell=(1, 1), status="idle")
    h.event(a.task_id, "q01", 1, "completed")
    h.take(h.d.qubot_state(idle, h.now))
    assert h.auctions and h.auctions[0].tasks[0].task_id == b.task_id


def test_restore_redispatches_queued_and_rechecks_held_tasks() -> None:
    h = Harness(recheck_grace_s=1.0)
    h.appear("q01", "q02")
    a, _ = h.submit(req("a"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    h.event(a.task_id, "q01", 1, "started")
    b, _ = h.submit(req("b"))
    h.bids({"q02": None})
    c, _ = h.submit(req("c", qubot="q09"))
    records = [r.model_copy(deep=True) for r in h.d.list()]

    h2 = Harness(recheck_grace_s=1.0)
    notes = h2.take(h2.d.restore(records, h2.now))
    assert of(notes, Note)
    h2.appear("q01", "q02")
    recheck = [s for s in h2.sends if s.assignment.task.task_id == a.task_id]
    assert recheck and recheck[0].qubot == "q01" and recheck[0].assignment.attempt == 1
    assert h2.auctions and h2.auctions[0].tasks[0].task_id == b.task_id  # queued goes out again
    nxt, _ = h2.submit(req("d"))
    assert nxt.task_id not in {a.task_id, b.task_id, c.task_id}
    h2.ack(recheck[0], duplicate=True)
    h2.event(a.task_id, "q01", 1, "completed", seq=9)  # re-published final event
    assert h2.d.get(a.task_id).state == "completed"
    assert h2.d.get(c.task_id).pinned == "q09"


def test_restored_task_whose_qubot_never_returns_is_requeued() -> None:
    h = Harness()
    h.appear("q01")
    a, _ = h.submit(req("a"))
    h.bids({"q01": 1.0})
    records = [r.model_copy(deep=True) for r in h.d.list()]
    h2 = Harness(recheck_grace_s=1.0)
    h2.take(h2.d.restore(records, h2.now))
    h2.step(500)
    assert h2.d.get(a.task_id).state == "assigned"
    h2.step(600)
    r = h2.d.get(a.task_id)
    assert r.state == "queued" and "did not come back" in r.history[-1].note


def peer_req(rid: str, peer: str, qubot: str | None = None) -> TaskRequest:
    return TaskRequest(request_id=rid, kind="teleport", params={"peer": peer, "state": [[0, 0], [1, 0]]}, qubot=qubot)


def test_the_peer_of_a_task_is_never_asked_to_bid_nor_wins() -> None:
    """Finding 1: the peer bid on its own task, won the tie, refused, for ever."""
    h = Harness()
    h.appear("q01", "q02", "q03")
    rec, _ = h.submit(peer_req("p", "q01"))
    assert h.auctions[0].qubots == ("q02", "q03")
    h.bids({"q01": 5.0, "q02": 5.0, "q03": 5.0})  # an unasked peer's bid does not count either
    r = h.d.get(rec.task_id)
    assert r.state == "assigned" and r.qubot == "q02" and r.attempts == 1


def test_a_task_whose_only_free_qubot_is_its_peer_waits_without_auctions() -> None:
    h = Harness()
    h.appear("q01")
    h.submit(peer_req("p", "q01"))
    assert not h.auctions


def test_refused_awards_do_not_count_as_attempts_and_lasting_refusals_fail_the_task() -> None:
    h = Harness(rebid_s=0.1, refusal_limit=2)
    h.appear("q01")
    rec, _ = h.submit(req("r1"))
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1], accepted=False, reason="busy")
    assert h.d.get(rec.task_id).attempts == 0  # busy: the award never ran, and counts for nothing
    h.step(200)
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1], accepted=False, reason="goal [1, 1] is blocked")
    r = h.d.get(rec.task_id)
    assert r.state == "queued" and r.attempts == 0 and "1 of 2" in r.history[-1].note
    h.step(200)
    h.bids({"q01": 1.0})
    assert h.sends[-1].assignment.attempt == 1  # the number of the award that would run
    h.ack(h.sends[-1], accepted=False, reason="goal [1, 1] is blocked")
    r = h.d.get(rec.task_id)
    assert r.state == "failed" and "refused 2 times" in (r.error or "") and r.attempts == 0
