"""Invariants of the dispatcher under random event sequences (hypothesis; the dispatcher
itself is deterministic, so every example replays exactly).

Whatever arrives in whatever order: one task per request_id; a final state never
changes; the history's last entry is the record's state and its stamps never go back;
a qubot holds at most one task in the dispatcher's books; a task only ever runs on its
pinned qubot; every published record was committed in the order it changed.
"""

from __future__ import annotations

from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from qubot_fleet.contract.messages import FINAL_STATES, Ack, Bid, TaskEvent, TaskRequest
from qubot_fleet.dispatch.actions import PublishRecord, QueryBids, SendAssignment
from qubot_fleet.dispatch.dispatcher import Dispatcher, DispatcherConfig, RequestConflict

MS = 1_000_000
QUBOTS = ["q01", "q02", "q03"]

op = st.one_of(
    st.tuples(st.just("submit"), st.integers(0, 5), st.integers(0, 9), st.sampled_from([None, None, "q01", "q03"])),
    st.tuples(st.just("cancel"), st.integers(0, 8)),
    st.tuples(st.just("appear"), st.sampled_from(QUBOTS)),
    st.tuples(st.just("vanish"), st.sampled_from(QUBOTS)),
    st.tuples(st.just("tick"), st.integers(1, 800)),
    st.tuples(st.just("bids"), st.lists(st.one_of(st.none(), st.floats(0, 50)), min_size=3, max_size=3)),
    st.tuples(st.just("ack"), st.sampled_from(["ok", "dup", "busy", "lost"])),
    st.tuples(
        st.just("event"),
        st.integers(0, 8),
        st.sampled_from(QUBOTS),
        st.integers(0, 3),
        st.sampled_from(["accepted", "started", "progress", "completed", "failed", "canceled", "rejected"]),
    ),
    st.tuples(st.just("follow"), st.sampled_from(["started", "completed", "failed"])),
    st.tuples(
        st.just("replay"),
        st.integers(0, 8),
        st.sampled_from(["accepted", "started", "completed", "failed", "canceled", "rejected"]),
    ),
)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(op, min_size=20, max_size=80))
# Two sequences random search finds only now and then, kept as fixed examples: a held
# qubot bidding lowest for a second task, and a holder reporting on a finished task.
@example(
    [
        ("appear", "q01"),
        ("submit", 1, 5, None),
        ("bids", [1.0, None, None]),
        ("appear", "q02"),
        ("submit", 2, 5, None),
        ("bids", [30.0, 40.0, None]),
    ]
)
@example(
    [
        ("appear", "q01"),
        ("submit", 1, 5, None),
        ("bids", [1.0, None, None]),
        ("follow", "started"),
        ("follow", "completed"),
        ("replay", 0, "failed"),
        ("replay", 0, "canceled"),
    ]
)
def test_invariants_hold_for_any_event_order(ops: list[tuple]) -> None:
    d = Dispatcher(DispatcherConfig(max_attempts=2, assign_max_tries=3, rebid_s=0.05))
    now = 1_700_000_000_000_000_000
    auctions: list[QueryBids] = []
    sends: list[SendAssignment] = []
    committed: dict[str, tuple[int, int]] = {}
    finals: dict[str, str] = {}
    pins: dict[str, str | None] = {}

    def take(actions) -> None:
        for a in actions:
            if isinstance(a, PublishRecord):
                r = a.record
                version = (r.updated_ns, len(r.history))
                assert version >= committed.get(r.task_id, (0, 0))
                committed[r.task_id] = version
            elif isinstance(a, QueryBids):
                auctions.append(a)
            elif isinstance(a, SendAssignment):
                sends.append(a)

    for o in ops:
        now += MS
        kind = o[0]
        ids = [r.task_id for r in d.list()]
        if kind == "submit":
            try:
                rec, created, actions = d.submit(
                    TaskRequest(
                        request_id=f"r{o[1]}", kind="navigate", params={"goal": [1, 1]}, priority=o[2], qubot=o[3]
                    ),
                    now,
                )
            except RequestConflict:  # the id names a task with another priority or pin
                continue
            pins.setdefault(rec.task_id, o[3] if created else pins.get(rec.task_id))
            take(actions)
        elif kind == "cancel" and ids:
            take(d.cancel(ids[o[1] % len(ids)], now)[1])
        elif kind == "appear":
            take(d.qubot_appeared(o[1], now))
        elif kind == "vanish":
            take(d.qubot_vanished(o[1], now))
        elif kind == "tick":
            now += o[1] * MS
            take(d.tick(now))
        elif kind == "bids" and auctions:
            a = auctions.pop(0)
            bids = [
                Bid(task_id=t.task_id, qubot=q, cost=c, declined=c is None, reason="busy" if c is None else None)
                for t in a.tasks
                for q, c in zip(QUBOTS, o[1])
                if q in a.qubots or c is None or c > 25
            ]  # unasked ones too, on every task of the round
            take(d.bids_collected(a.auction, bids, now))
        elif kind == "ack" and sends:
            s = sends.pop(0)
            x = s.assignment
            if o[1] == "lost":
                take(d.assign_result(s.qubot, x, None, "no reply", now))
            else:
                ack = Ack(
                    task_id=x.task.task_id,
                    qubot=s.qubot,
                    attempt=x.attempt,
                    accepted=o[1] != "busy",
                    duplicate=o[1] == "dup",
                    reason="busy" if o[1] == "busy" else None,
                )
                take(d.assign_result(s.qubot, x, ack, None, now))
        elif kind == "event" and ids:
            tid = ids[o[1] % len(ids)]
            take(d.task_event(TaskEvent(task_id=tid, qubot=o[2], attempt=o[3], event=o[4], seq=0, stamp_ns=now), now))
        elif kind == "replay" and ids:  # the holder of the task's latest attempt reports, whatever its state
            r = d.get(ids[o[1] % len(ids)])
            qubot, attempt = d.holder(r)
            if qubot is not None:
                take(
                    d.task_event(
                        TaskEvent(task_id=r.task_id, qubot=qubot, attempt=attempt, event=o[2], seq=0, stamp_ns=now), now
                    )
                )
        elif kind == "follow":
            held = [r for r in d.list() if r.state in ("assigned", "underway")]
            if held:
                r = held[0]
                take(
                    d.task_event(
                        TaskEvent(
                            task_id=r.task_id, qubot=r.qubot, attempt=r.attempts, event=o[1], seq=0, stamp_ns=now
                        ),
                        now,
                    )
                )

        records = d.list()
        assert len({r.request_id for r in records}) == len(records)
        holders = [r.qubot for r in records if r.state in ("assigned", "underway")]
        assert len(holders) == len(set(holders)), "a qubot holds two tasks"
        for r in records:
            assert r.history and r.history[-1].state == r.state
            stamps = [s.stamp_ns for s in r.history]
            assert stamps == sorted(stamps)
            if r.task_id in finals:
                assert r.state == finals[r.task_id], "a final state changed"
            elif r.state in FINAL_STATES:
                finals[r.task_id] = r.state
            if r.state in ("assigned", "underway") and pins.get(r.task_id):
                assert r.qubot == pins[r.task_id], "a pinned task ran elsewhere"
            assert committed.get(r.task_id) == (r.updated_ns, len(r.history)), "a change was not published"
