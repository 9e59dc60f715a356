"""The load generator's stand-ins speak the wire contract, and one mainframe under them works.

1. Every message a stand-in sends (states idle, busy, offline; Bid, Bids, Ack; TaskEvents)
   decodes with the contract's models, and a task goes accepted -> started -> completed,
   its final event put again until the mainframe's record shows it has it.
2. A real router, a real mainframe (ledger, recording) and one generator of 50
   stand-ins for a few seconds: every state sent is recorded, tasks are assigned and
   completed (bench/mainframe.run_size, read back through qubot_fleet.recording).
3. A bad query to a stand-in's queryable gets an error reply; the generator goes on
   answering and publishing.
"""

from __future__ import annotations

import json

import pytest

from qubot_fleet.bench.stand_ins import StandIns, stand_in_ids
from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import decode, encode

pytestmark = pytest.mark.long  # tens of seconds: scheduled first (conftest.py)

IDS = stand_in_ids(1, 3)
CELLS = [(1, 1), (1, 2), (2, 1)]


def _record(task_id: str = "t0001", goal: tuple[int, int] = (3, 4), state: str = "assigned", attempts: int = 1):
    return m.TaskRecord(
        task_id=task_id,
        request_id=f"r-{task_id}",
        kind="navigate",
        params={"goal": list(goal)},
        state=state,
        attempts=attempts,
        created_ns=1,
        updated_ns=1,
    )


def _wire(msg: m.Message) -> m.Message:
    """Through the codec, as the mainframe receives it."""
    return decode(encode(msg), type(msg))


def test_stand_ins_speak_the_contract() -> None:
    core = StandIns(IDS, CELLS, "rooms_with_corridor", seed=3, task_s=(0.2, 0.2), now_ns=m.now_ns())
    idle = decode(core.state("q0001", m.now_ns()), m.QubotState)
    assert (idle.id, idle.seq, idle.status, idle.traffic, idle.kinds) == ("q0001", 0, "idle", None, ["navigate"])
    assert decode(core.state("q0001", m.now_ns()), m.QubotState).seq == 1  # seq counts up per stand-in

    batch = _wire(m.BidRequest(auction=7, tasks=[_record("t0001", (3, 4)), _record("t0002", (1, 1))]))
    bids = _wire(core.bids("q0001", batch))
    assert bids.qubot == "q0001" and bids.auction == 7
    assert [b.cost for b in bids.bids] == [5.0, 0.0]  # Manhattan distance from (1, 1)
    assert _wire(core.bid("q0002", _record())).cost == 4.0  # from (1, 2)

    ack, events = core.assign("q0001", _wire(m.Assignment(task=_record(), attempt=1)), 0.0, m.now_ns())
    assert _wire(ack).accepted and [e.event for e in map(_wire, events)] == ["accepted"]
    busy = decode(core.state("q0001", m.now_ns()), m.QubotState)
    assert (busy.status, busy.task_id, busy.goal) == ("busy", "t0001", (3, 4))
    assert _wire(core.bid("q0001", _record("t0009"))).declined  # busy
    again, _ = core.assign("q0001", m.Assignment(task=_record(), attempt=1), 0.0, m.now_ns())
    assert again.accepted and again.duplicate
    other, _ = core.assign("q0001", m.Assignment(task=_record("t0003"), attempt=1), 0.0, m.now_ns())
    assert not other.accepted and other.reason == "busy"

    started = [_wire(e) for e in core.tick(0.15, m.now_ns())]
    assert [e.event for e in started] == ["started"]
    assert core.tick(0.2, m.now_ns()) == []  # not done yet: 0.1 s to start, 0.2 s to run
    done = [_wire(e) for e in core.tick(0.31, m.now_ns())]
    assert [(e.event, e.task_id, e.attempt) for e in done] == [("completed", "t0001", 1)]
    assert done[0].result == {"cell": [3, 4], "moves": 5}
    seqs = [e.seq for e in [*map(_wire, events), *started, *done]]
    assert seqs == sorted(set(seqs))  # event seqs count up per stand-in
    after = decode(core.state("q0001", m.now_ns()), m.QubotState)
    assert (after.status, after.cell, after.task_id) == ("idle", (3, 4), None)

    assert [e.event for e in core.tick(1.4, m.now_ns())] == ["completed"]  # resent: no record yet
    core.acknowledged(_record(state="completed"))
    assert core.tick(5.0, m.now_ns()) == []  # the record was final: resends end

    ack, _ = core.assign("q0002", m.Assignment(task=_record("t0004"), attempt=2), 0.0, m.now_ns())
    cancel, canceled = core.assign("q0002", m.Assignment(task=_record("t0004"), attempt=2, op="cancel"), 0.1, 1)
    assert cancel.accepted and [_wire(e).event for e in canceled] == ["canceled"]
    assert decode(core.state("q0002", m.now_ns(), "offline"), m.QubotState).status == "offline"


@pytest.mark.timeout(240)
def test_one_mainframe_under_a_generator(tmp_path) -> None:
    from qubot_fleet.bench.mainframe import run_size

    r = run_size(50, seconds=4.0, task_rate=3.0, generators=1, run_dir=tmp_path, seed=1)
    assert r.unreported == 0 and r.sent > 50 * 10 * 4 * 0.5  # 10 Hz for the window at least
    assert r.recorded == r.sent and r.lost == 0 and r.window_missing == 0
    assert r.submitted >= 3 and len(r.assigned_ms) == r.submitted  # every task submitted was assigned
    assert r.states.get("completed", 0) >= 1
    assert r.mainframe_cpu > 0 and r.window_states > 0


@pytest.mark.timeout(120)
def test_bad_query_gets_an_error_and_the_generator_goes_on(procs, router, session) -> None:
    import zenoh

    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.mesh import rpc
    from qubot_fleet.ops.process import ProcessSpec
    from tests.conftest import wait_until

    keys = Keys("lgbad")
    args = ["--fleet", "lgbad", *router.mesh_args, "--qubots", "3", "--task-s", "0.1", "0.2"]
    gen = procs.supervisor.spawn(
        ProcessSpec("loadgen", args, module="qubot_fleet.bench.loadgen", ready="loadgen ready"), ready_timeout=60
    )
    replies = list(session.get(keys.qubot_bids("q0002"), payload=b"{not json", timeout=5.0))
    assert len(replies) == 1 and replies[0].err is not None
    err = decode(replies[0].err.payload.to_bytes(), m.ErrorReply)
    assert err.error == "not-json"
    wrong = list(session.get(keys.qubot_assign("q0002"), payload=b'{"task": 3}', timeout=5.0))
    assert decode(wrong[0].err.payload.to_bytes(), m.ErrorReply).error == "schema"
    bids = rpc.call(session, keys.qubot_bids("q0002"), m.Bids, m.BidRequest(auction=1, tasks=[_record()]), timeout=5)
    assert bids.qubot == "q0002" and len(bids.bids) == 1  # still answering
    seen: list[bytes] = []
    sub = session.declare_subscriber(keys.qubot_state("q0003"), lambda s: seen.append(s.payload.to_bytes()))
    wait_until(lambda: len(seen) >= 3, 10, "states from q0003 after the bad queries")
    sub.undeclare()
    report = wait_until(lambda: gen.last_json("loadgen-report "), 10, "a loadgen report")
    wait_until(lambda: (gen.last_json("loadgen-report ") or report)["rejected"].get("schema"), 10, "counted")
    last = gen.last_json("loadgen-report ") or {}
    assert last["rejected"] == {"not-json": 1, "schema": 1}, json.dumps(last)
    assert gen.alive()
    del zenoh
