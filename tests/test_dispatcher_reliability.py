"""Issue 14's dispatcher rules, driven by events with a fake clock (no network, no disk):
the progress deadline and the bench, holds while the link is down, a failed task
withdrawing every attempt, and final records leaving memory for the archive."""

from __future__ import annotations

from test_dispatcher_rules import MS, Harness, req

from qubot_fleet.contract.messages import TaskRecord
from qubot_fleet.dispatch.actions import SendAssignment


def award(h: Harness, rid: str, qubot: str = "q01", cost: float = 1.0) -> str:
    rec, _ = h.submit(req(rid))
    h.bids({qubot: cost})
    h.ack(h.sends[-1])
    return rec.task_id


def cancels(h: Harness) -> list[SendAssignment]:
    return [s for s in h.sends if s.assignment.op == "cancel"]


def test_a_silent_holder_is_withdrawn_and_requeued_and_benched_after_two_strikes() -> None:
    h = Harness(underway_within_s=5.0, progress_every_s=15.0, strikes_limit=2, bench_s=60.0)
    h.appear("q01", "q02")
    t = award(h, "r1")
    h.step(4900)
    assert h.d.get(t).state == "assigned"  # within the deadline: nothing happens
    h.event(t, "q01", 1, "started")
    h.step(14_000)
    h.event(t, "q01", 1, "progress")  # progress resets the clock
    h.step(14_000)
    assert h.d.get(t).state == "underway"
    h.step(1_100)  # 15.1 s since the last progress
    rec = h.d.get(t)
    assert rec.state == "queued" and "silent" in rec.history[-1].note
    assert [(c.qubot, c.assignment.attempt) for c in cancels(h)] == [("q01", 1)]
    assert h.d.qubots["q01"].strikes == 1 and not h.d.benched(h.now)
    h.ack(cancels(h)[-1])
    # the round that started with the requeue asked q02 only (q01 still held the cancel):
    # a bid counts only from a qubot asked for that task, so q02 passes; the next asks both
    assert h.auctions[0].qubots == ("q02",)
    h.bids({"q02": None})
    h.step(600)
    h.bids({"q01": 0.5, "q02": 3.0})  # q01 wins again, then is silent again
    h.ack(h.sends[-1])
    h.step(5_100)
    assert "q01" in h.d.benched(h.now) and h.d.get(t).state == "queued"
    h.ack(cancels(h)[-1])
    h.step(10)
    assert h.auctions and h.auctions[-1].qubots == ("q02",)  # benched: not asked


def test_tokens_gone_while_the_link_is_down_hold_the_attempt_and_recheck_it() -> None:
    h = Harness(hold_s=10.0)
    h.appear("q01")
    t = award(h, "r1")
    h.event(t, "q01", 1, "started")
    h.take(h.d.qubot_vanished("q01", h.now, link_down=True))
    h.step(3_000)
    assert h.d.get(t).state == "underway" and h.d.get(t).attempts == 1
    h.appear("q01")
    recheck = h.sends[-1]
    assert recheck.assignment.op == "run" and recheck.assignment.attempt == 1  # the same Assignment
    h.ack(recheck, duplicate=True)
    h.event(t, "q01", 1, "completed", result={"moves": 3})
    assert h.d.get(t).state == "completed" and h.d.get(t).attempts == 1


def test_a_held_attempt_whose_qubot_does_not_return_is_lost_after_the_hold() -> None:
    h = Harness(hold_s=10.0)
    h.appear("q01")
    t = award(h, "r1")
    h.take(h.d.qubot_vanished("q01", h.now, link_down=True))
    h.step(9_900)
    assert h.d.get(t).state == "assigned"
    h.step(200)
    assert h.d.get(t).state == "queued" and "did not come back" in h.d.get(t).history[-1].note


def test_a_failed_task_withdraws_every_attempt_still_running() -> None:
    h = Harness(max_attempts=3)
    h.appear("q01", "q02")
    t = award(h, "r1", "q01")
    h.take(h.d.qubot_vanished("q01", h.now))  # requeued; q01 keeps running attempt 1 (a partition)
    h.appear("q01")
    h.step(600)
    h.bids({"q02": 1.0})
    h.ack(h.sends[-1])
    h.event(t, "q02", 2, "failed", error="blocked")
    assert h.d.get(t).state == "failed"
    assert [(c.qubot, c.assignment.attempt) for c in cancels(h)] == [("q01", 1)]


class _Archive:
    def __init__(self) -> None:
        self.records: dict[str, TaskRecord] = {}

    def task(self, task_id: str) -> TaskRecord | None:
        return self.records.get(task_id)

    def by_request(self, request_id: str) -> TaskRecord | None:
        return next((r for r in self.records.values() if r.request_id == request_id), None)


def test_final_records_leave_memory_and_are_read_back_from_the_archive() -> None:
    h = Harness(keep_final=3)
    archive = _Archive()
    h.d.archive = archive
    h.appear("q01")
    done = []
    for i in range(6):
        t = award(h, f"r{i}")
        h.event(t, "q01", 1, "completed", result={"i": i})
        done.append(t)
        h.now += 10 * MS
    for rec in h.published:
        archive.records[rec.task_id] = rec  # what the ledger holds
    assert set(h.d.tasks) == set(done[-3:])  # the 3 most recent final ones
    assert h.d.counts() == {"completed": 6}
    assert h.d.get(done[0]).result == {"i": 0}  # from the archive
    again, created = h.submit(req("r0"))
    assert not created and again.task_id == done[0]


def test_a_slow_bidder_whose_state_is_fresh_is_benched_later_than_a_mute_one() -> None:
    """Issue 20's shaped mesh: remote qubots behind 20 ms links answered after the bid
    window and 24-95 of 96 were benched within seconds. A qubot whose state keeps coming
    is alive, so only `slow_bids_factor` (4) times the silences bench it; a qubot that
    says nothing at all is benched after `silent_bids_limit` (5), as before."""
    from qubot_fleet.contract.messages import QubotState

    h = Harness(silent_bids_limit=5, slow_bids_factor=4, state_fresh_s=2.0, rebid_s=0.5)
    h.appear("q01", "q02", "q03")
    h.submit(req("r1"))
    rounds = {"q01": None, "q02": None}  # the round in which each was benched
    for n in range(1, 25):
        state = QubotState(id="q02", seq=n, stamp_ns=h.now, cell=(0, 0), status="idle")
        h.take(h.d.qubot_state(state, h.now))  # q02's states keep coming; q01 says nothing
        h.bids({"q03": None})  # only q03 answers (busy): q01 and q02 each miss one more
        for q in rounds:
            if rounds[q] is None and q in h.d.benched(h.now):
                rounds[q] = n
        h.step(600)  # past rebid_s: the next round
        if not h.auctions:
            break
    assert rounds["q01"] == 5
    assert rounds["q02"] == 20
