"""The late-completion rule of the dispatcher (pure, no network).

A qubot cut off by a partition loses its task to a requeue, but may finish it anyway
and report when the link is back. Rule (dispatcher.py): a `completed` event of an
earlier attempt that was really awarded to that qubot is accepted while the task is not
final; the record is completed once, its history shows both attempts, and the attempt
under way elsewhere is withdrawn (op=cancel), whose later events are then stale.
"""

from __future__ import annotations

from test_dispatcher_rules import Harness, of, req

from qubot_fleet.dispatch.actions import PublishRecord, SendAssignment


def _requeued_and_reassigned(h: Harness) -> str:
    h.appear("q01", "q02")
    rec, _ = h.submit(req("r1"))
    tid = rec.task_id
    h.bids({"q01": 1.0})
    h.ack(h.sends[-1])
    h.event(tid, "q01", 1, "started")
    h.take(h.d.qubot_vanished("q01", h.now))  # the partition: q01's token is gone
    h.bids({"q02": 3.0})
    h.ack(h.sends[-1])
    h.event(tid, "q02", 2, "started")
    assert h.d.get(tid).state == "underway" and h.d.get(tid).attempts == 2
    return tid


def test_late_completion_of_a_requeued_attempt_completes_the_task_once_and_withdraws_the_other() -> None:
    h = Harness()
    tid = _requeued_and_reassigned(h)
    h.take(h.d.qubot_appeared("q01", h.now))  # the link is back
    actions = h.event(tid, "q01", 1, "completed", result={"cell": [1, 1], "moves": 3})
    rec = h.d.get(tid)
    assert rec.state == "completed" and rec.qubot == "q01" and rec.result["moves"] == 3
    assert rec.attempts == 2  # two attempts were made
    assert [(s.state, s.qubot) for s in rec.history] == [
        ("queued", None),
        ("assigned", "q01"),
        ("underway", "q01"),
        ("queued", None),
        ("assigned", "q02"),
        ("underway", "q02"),
        ("completed", "q01"),
    ]
    assert "late completion of attempt 1 by q01" in rec.history[-1].note
    cancels = [a for a in of(actions, SendAssignment) if a.assignment.op == "cancel"]
    assert [(c.qubot, c.assignment.attempt) for c in cancels] == [("q02", 2)]
    assert len([r for r in of(actions, PublishRecord) if r.record.state == "completed"]) == 1
    # the withdrawn attempt's own news is stale now: the record stays as it is
    stale = h.d.stats["stale-event"]
    h.event(tid, "q02", 2, "completed", result={"cell": [1, 1], "moves": 9})
    h.event(tid, "q02", 2, "canceled")
    assert h.d.get(tid).result["moves"] == 3 and h.d.stats["stale-event"] == stale + 2
    assert h.d.stats["late-completion"] == 1


def test_only_a_completion_of_an_awarded_attempt_counts_as_late() -> None:
    h = Harness()
    tid = _requeued_and_reassigned(h)
    h.event(tid, "q01", 1, "failed")  # late failure: stale
    h.event(tid, "q01", 1, "progress")
    h.event(tid, "q02", 1, "completed")  # q02 never held attempt 1
    h.event(tid, "q01", 3, "completed")  # no attempt 3 yet
    assert h.d.get(tid).state == "underway" and h.d.stats["late-completion"] == 0
    assert h.d.stats["stale-event"] >= 4
