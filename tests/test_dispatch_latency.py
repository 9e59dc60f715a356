"""No fixed wait on an idle qubot's path: a task that arrives while a free qubot exists is
auctioned in the step it arrives, even while another round waits for its bids, and a
burst is what was already waiting, never what keeps arriving while it is handled.

Pure tests drive the dispatcher and the inbox by hand; the last test runs real processes
(a router, the mainframe, a real qubot and a raw slow bidder: tests/faults_raw_qubot.py).
"""

from __future__ import annotations

import concurrent.futures as cf
from pathlib import Path
from typing import Any

import pytest
from conftest import Processes, start_router
from faults_harness import mainframe_sees, observe, start_mainframe, start_qubot, submit, wait_task
from test_dispatcher_batch import answer
from test_dispatcher_rules import Harness, req
from test_faults_bad_messages import raw_qubot

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.nodes.mainframe.events import QubotStateSample, Submit, TaskEventSample, TokenChange
from qubot_fleet.nodes.mainframe.inbox import Inbox
from qubot_fleet.nodes.mainframe.node import Mainframe, MainframeOptions

KEYS = Keys("default")


def test_a_task_is_auctioned_in_the_step_it_arrives_while_another_round_waits() -> None:
    h = Harness()
    h.appear("q01")
    first, _ = h.submit(req("first"))
    assert [(r.tasks[0].task_id, r.qubots) for r in h.auctions] == [(first.task_id, ("q01",))]
    h.appear("q02")  # free, and not asked by the round in flight
    second, _ = h.submit(req("second"))
    assert len(h.auctions) == 2, "the second task waited for the first round's bids"
    rnd = h.auctions[1]
    assert [t.task_id for t in rnd.tasks] == [second.task_id] and rnd.qubots == ("q02",)
    assert {r.number for r in h.d.open_rounds()} == {h.auctions[0].auction, rnd.auction}
    h.auctions.reverse()  # the later round answers first: each is its own
    answer(h, {(second.task_id, "q02"): 4.0})
    answer(h, {(first.task_id, "q01"): 7.0})
    assert (h.d.get(first.task_id).qubot, h.d.get(second.task_id).qubot) == ("q01", "q02")
    assert not h.d.open_rounds()


def test_rounds_side_by_side_never_share_a_qubot_or_a_task() -> None:
    h = Harness()
    h.appear("q01", "q02")
    ids = [h.submit(req(f"r{i}"))[0].task_id for i in range(4)]
    h.appear("q03")
    more = h.submit(req("late"))[0].task_id
    asked = [set(r.qubots) for r in h.auctions]
    priced = [{t.task_id for t in r.tasks} for r in h.auctions]
    assert len(h.auctions) == 2 and not asked[0] & asked[1] and not priced[0] & priced[1]
    assert asked[1] == {"q03"} and priced[1] <= {*ids, more}


def test_a_burst_is_what_was_waiting_not_what_keeps_arriving() -> None:
    box: Inbox[object] = Inbox(slow=(QubotStateSample,))
    first = [TaskEventSample(f"qf/f/qubot/q01/event/{i}", b"{}") for i in range(3)]
    states = [QubotStateSample(f"qf/f/qubot/q{i:02d}/state", b"{}") for i in range(100)]
    for e in [*first, *states]:
        box.put(e)
    head = box.get_nowait()
    burst = box.behind(head)
    box.put(TaskEventSample("qf/f/qubot/q01/event/late", b"{}"))
    assert [head, *burst] == first  # the states behind are not in it, nor what came after
    state = box.get_nowait()
    assert isinstance(state, TaskEventSample)  # the late event still goes before states
    state = box.get_nowait()
    assert box.behind(state) == states[1:65]  # a slow lane burst is short: a query waits little


@pytest.fixture
def mainframe(session: Any, tmp_path: Path) -> Any:
    mf = Mainframe(session, MainframeOptions(db=str(tmp_path / "fleet.db")))
    yield mf
    mf.close()


def test_a_steady_stream_of_arrivals_does_not_hold_an_idle_qubots_round(mainframe: Mainframe) -> None:
    """Each event handled brings another (arrivals as fast as the loop takes them in): the
    submit's round starts once what was waiting with it is in."""
    mainframe._handle(TokenChange(KEYS.qubot_token("q01"), alive=True))
    handled: list[object] = []
    real = mainframe._handle

    def handle(event: Any) -> None:
        handled.append(event)
        real(event)
        mainframe._events.put(TaskEventSample(KEYS.qubot_event("q01"), b"{not json"))

    mainframe._handle = handle  # type: ignore[method-assign]
    query = Submit(request=m.TaskRequest(request_id="r1", kind="navigate", params={"goal": [1, 1]}), reply=cf.Future())
    mainframe._events.put(TaskEventSample(KEYS.qubot_event("q01"), b"{not json"))  # waiting behind the submit
    mainframe._take_in(query)
    assert len(handled) == 2, f"the burst went on for {len(handled)} events"
    mainframe._execute(mainframe.dispatcher.tick(m.now_ns()))  # the loop's tick right after
    (rnd,) = mainframe.dispatcher.open_rounds()
    assert rnd.tasks == (query.reply.result(timeout=1).task_id,)


def to_assigned_ms(rec: m.TaskRecord) -> float:
    queued = rec.history[0].stamp_ns
    assigned = next(s.stamp_ns for s in rec.history if s.state == "assigned")
    return (assigned - queued) / 1e6


SLOW_S = 0.6  # the raw bidder's delay: a round waiting for it stays open this long


@pytest.mark.slow
def test_a_slow_bidder_does_not_delay_a_free_qubots_task(procs: Processes, tmp_path: Path) -> None:
    """q02 answers bids after 0.6 s: a task pinned to it keeps its round open that long.
    A task submitted meanwhile goes to q01 (free, not asked) at once: well under the slow
    bid (a generous bound for a loaded machine; the round itself takes milliseconds)."""
    router = start_router(procs)
    q01 = start_qubot(procs, "q01", "0,0", ["-m", "client", *router.mesh_args])
    slow = raw_qubot(procs, "q02", "slow", [*router.mesh_args, "--delay", f"{SLOW_S:g}"])
    mf = start_mainframe(procs, tmp_path / "fleet.db", router.mesh_args, extra=["--bid-window", "2"])
    with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
        heard, subs = observe(session)
        mf.wait_for("mainframe ready", timeout=60)
        q01.wait_for("qubot q01 ready", timeout=60)
        slow.wait_for("raw qubot q02 ready", timeout=60)
        mainframe_sees(heard, {"q01", "q02"})
        for i in range(3):
            pinned = submit(session, (0, 1), qubot="q02")
            slow.wait_for(f"{pinned.task_id}", timeout=10)  # its round is open, waiting for q02
            rec = submit(session, (0, 1) if i % 2 == 0 else (0, 0))
            rec = wait_task(session, rec.task_id, lambda r: r.state in m.FINAL_STATES, 20, "final")
            assert rec.state == "completed" and rec.qubot == "q01", rec.history
            ms = to_assigned_ms(rec)
            assert ms < SLOW_S * 1e3 / 3, f"{rec.task_id} waited {ms:.0f} ms for a round it was not in"
            wait_task(session, pinned.task_id, lambda r: r.state == "assigned", 10, "the pinned task assigned")
            rpc.call(session, KEYS.mainframe_cancel(pinned.task_id), m.TaskRecord, timeout=5)
            slow.wait_for(f"assigned {pinned.task_id} 1 cancel", timeout=10)  # q02 is free again
        for sub in subs:
            sub.undeclare()
