"""The mainframe's loop takes typed events: fed one by one here (on a real zenoh session
and a real SQLite ledger, without the loop thread), each becomes its dispatcher call, a
query gets its answer on its Future, and bad input is a counted rejection, never a crash."""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
from pathlib import Path
from typing import Any

import pytest

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc
from qubot_fleet.nodes.mainframe.events import (
    BidsCollected,
    GetTask,
    QubotStateSample,
    Submit,
    TaskEventSample,
    TokenChange,
)
from qubot_fleet.nodes.mainframe.node import Mainframe, MainframeOptions

KEYS = Keys("default")


@pytest.fixture
def mainframe(session: Any, tmp_path: Path) -> Any:
    mf = Mainframe(session, MainframeOptions(db=str(tmp_path / "fleet.db")))
    yield mf
    mf.close()


def submit(mf: Mainframe, **kw: Any) -> m.TaskRecord:
    query = Submit(
        request=m.TaskRequest(request_id="r1", kind="navigate", params={"goal": [1, 1]}, **kw), reply=cf.Future()
    )
    mf._handle(query)
    return query.reply.result(timeout=1)


def test_events_are_values(mainframe: Mainframe) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        TokenChange(KEYS.qubot_token("q01"), True).alive = False  # type: ignore[misc]


def test_each_event_is_its_dispatcher_call(mainframe: Mainframe) -> None:
    mainframe._handle(TokenChange(KEYS.qubot_token("q01"), alive=True))
    assert mainframe.dispatcher.qubots["q01"].alive
    rec = submit(mainframe, qubot="q01")
    assert rec.state == "queued" and rec.pinned == "q01"
    (auction,) = mainframe.dispatcher.open_rounds()
    assert auction.tasks == (rec.task_id,)
    bid = m.Bid(task_id=rec.task_id, qubot="q01", cost=2.0)
    mainframe._handle(BidsCollected(auction.number, (bid,)))
    assert mainframe.dispatcher.get(rec.task_id).state == "assigned"
    event = m.TaskEvent(task_id=rec.task_id, qubot="q01", attempt=1, event="started", seq=0, stamp_ns=m.now_ns())
    mainframe._handle(TaskEventSample(KEYS.qubot_event("q01"), encode(event)))
    got = GetTask(task_id=rec.task_id, reply=cf.Future())
    mainframe._handle(got)
    assert got.reply.result(timeout=1).state == "underway"
    assert mainframe.ledger.get(rec.task_id).state == "underway"  # saved before it was answered
    mainframe._handle(TokenChange(KEYS.qubot_token("q01"), alive=False))
    assert mainframe.dispatcher.get(rec.task_id).state == "underway"  # judged once the token stays gone
    settle_ns = int(mainframe.dispatcher.config.vanish_settle_s * 1e9)
    mainframe._execute(mainframe.dispatcher.tick(m.now_ns() + settle_ns))  # the loop's tick, once it is time
    assert mainframe.dispatcher.get(rec.task_id).state == "queued"  # lost with its qubot


def test_bad_input_is_rejected_and_counted(mainframe: Mainframe) -> None:
    mainframe._handle(TaskEventSample(KEYS.qubot_event("q01"), b"{not json"))
    state = m.QubotState(id="q02", seq=0, stamp_ns=1, cell=(0, 0), status="idle")
    mainframe._handle(QubotStateSample(KEYS.qubot_state("q01"), encode(state)))  # q02's state on q01's key
    mainframe._handle(TokenChange("qf/default/qubot/Q!", alive=True))
    mainframe._handle(TokenChange(KEYS.mainframe_token, alive=True))  # a token that names no qubot
    unknown = GetTask(task_id="t9999", reply=cf.Future())
    mainframe._handle(unknown)
    with pytest.raises(rpc.RequestError, match="unknown-task"):
        unknown.reply.result(timeout=1)
    assert mainframe.rejections.snapshot() == {"bad-event": 1, "bad-state": 1, "bad-token": 2}
    assert not mainframe.dispatcher.qubots.get("q02")


def test_a_query_waiting_at_close_gets_an_answer(mainframe: Mainframe) -> None:
    waiting = GetTask(task_id="t0001", reply=cf.Future())
    mainframe._events.put(waiting)
    mainframe.close()
    with pytest.raises(rpc.RequestError, match="shutting-down"):
        waiting.reply.result(timeout=1)
