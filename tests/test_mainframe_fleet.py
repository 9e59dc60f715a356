"""The mainframe with real processes: a router, the mainframe and three real qubots
(`qubot-fleet qubot`), started once for this module (qubots take seconds to start).

Every test stands alone, in any order: each makes the tasks it asserts on (pinning them
to a qubot where the order of events matters) and leaves the fleet as it found it, idle
and whole. A test that stops the mainframe starts the next one (`restart_mainframe`); a
test that kills a qubot starts its replacement.
"""

from __future__ import annotations

import json
import signal
import sqlite3
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, Processes, Router, Supervised, start_router, wait_until
from faults_harness import submit_request

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.dispatch.task_ids import number
from qubot_fleet.mesh import rpc
from qubot_fleet.mesh.matching import wait_matching

pytestmark = [pytest.mark.slow, pytest.mark.long]

KEYS = Keys("default")
QUBOTS = {"q01": "0,0", "q02": "12,12", "q03": "0,12"}
CORNERS = [(0, 0), (0, 12), (12, 0), (12, 12)]
GOALS = [(0, 6), (12, 6), (6, 0), (6, 12), (0, 3), (12, 9), (4, 0), (8, 12), (0, 9), (12, 3)]


@dataclass
class Fleet:
    procs: Processes
    router: Router
    mainframe: Supervised
    db: Path
    record: Path  # the running mainframe's recording
    session: Any
    qubots: dict[str, Supervised]
    heartbeats: list[bytes]  # every MainframeState heard, newest last (appended in zenoh's thread)
    runs: int = 0

    def start_mainframe(self) -> Supervised:
        """A mainframe on the fleet's ledger, recording to a file of its own; returns once
        it has seen every qubot."""
        self.runs += 1
        self.record = self.db.with_name(f"fleet-{self.runs}.mcap")
        args = ["mainframe", "--db", str(self.db), "--record", str(self.record), "--map", "rooms_with_corridor"]
        self.mainframe = self.procs.start(*args, *self.router.mesh_args, name="mainframe")
        self.mainframe.wait_for("mainframe ready", timeout=30)
        self.wait_heartbeat(lambda st: set(QUBOTS) <= set(st.qubots), f"mainframe seeing {sorted(QUBOTS)}")
        return self.mainframe

    def restart_mainframe(self) -> Path:
        """Stop the mainframe (its recording is finished) and start the next; the finished file."""
        finished = self.record
        self.mainframe.signal(signal.SIGTERM)
        assert self.mainframe.wait_exit(15) == 0, self.mainframe.tail()
        self.start_mainframe()
        return finished

    def wait_heartbeat(self, pred: Any, what: str, timeout: float = 20) -> m.MainframeState:
        """The newest MainframeState, once one heard from now on satisfies `pred`."""
        n = len(self.heartbeats)

        def newest() -> m.MainframeState | None:
            if len(self.heartbeats) <= n:
                return None
            st = m.MainframeState.model_validate_json(self.heartbeats[-1])
            return st if pred(st) else None

        return wait_until(newest, timeout, what)

    def submit(
        self,
        goal: tuple[int, int] | None = None,
        priority: int = 5,
        qubot: str | None = None,
        request_id: str | None = None,
        kind: str = "navigate",
        params: dict | None = None,
    ) -> m.TaskRecord:
        req = m.TaskRequest(
            request_id=request_id or uuid.uuid4().hex,
            kind=kind,
            params=params if params is not None else {"goal": list(goal or (0, 0))},
            priority=priority,
            qubot=qubot,
        )
        return submit_request(self.session, req)

    def get(self, task_id: str) -> m.TaskRecord:
        return rpc.call(self.session, KEYS.mainframe_task(task_id), m.TaskRecord, timeout=5)

    def wait(self, task_id: str, states: set[str], timeout: float = 30) -> m.TaskRecord:
        last: list[m.TaskRecord] = []

        def reached() -> m.TaskRecord | None:
            last[:] = [self.get(task_id)]
            return last[0] if last[0].state in states else None

        return wait_until(reached, timeout, lambda: f"{task_id} in {sorted(states)} (last: {last[-1:]})")

    def qubot_cell(self, qubot: str) -> tuple[int, int]:
        got: list[m.QubotState] = []
        sub = self.session.declare_subscriber(
            KEYS.qubot_state(qubot), lambda s: got.append(m.QubotState.model_validate_json(s.payload.to_bytes()))
        )
        try:
            wait_until(lambda: got, 5, f"a state from {qubot}")
        finally:
            sub.undeclare()
        return tuple(got[-1].cell)  # type: ignore[return-value]

    def far_corner(self, qubot: str) -> tuple[int, int]:
        r, c = self.qubot_cell(qubot)
        return max(CORNERS, key=lambda g: abs(g[0] - r) + abs(g[1] - c))


def cli(fleet: Fleet, *args: str, timeout: float = 40) -> subprocess.CompletedProcess:
    t0 = time.monotonic()
    # A generous --timeout: the machine may be busy; "no mainframe" is tested elsewhere.
    out = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", *args, "--timeout", "15", *fleet.router.mesh_args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=str(ROOT),
    )
    print(f"cli {' '.join(args)}: {time.monotonic() - t0:.2f} s", file=sys.stderr)
    return out


def start_qubot(procs: Processes, router: Router, qubot: str, start: str, seed: int) -> Supervised:
    args = ["qubot", "--id", qubot, "--start", start, "--rate", "10", "--seed", str(seed)]
    return procs.start(*args, *router.mesh_args, name=qubot)


@pytest.fixture(scope="module")
def module_fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    from qubot_fleet.mesh.session import MeshOptions, open_session

    procs = Processes()
    try:
        router = start_router(procs)
        folder = tmp_path_factory.mktemp("mainframe")
        qubots = {q: start_qubot(procs, router, q, start, i) for i, (q, start) in enumerate(QUBOTS.items())}
        with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
            # q99: alive (its liveliness token, held by this test) but it never bids, so a task
            # pinned to it waits queued (the mainframe refuses a pin to a qubot not alive)
            mute = session.liveliness().declare_token(KEYS.qubot_token("q99"))
            heartbeats: list[bytes] = []
            sub = session.declare_subscriber(KEYS.mainframe_state, lambda s: heartbeats.append(s.payload.to_bytes()))
            for q, child in qubots.items():
                child.wait_for(f"qubot {q} ready", timeout=60)
            f = Fleet(procs, router, None, folder / "fleet.db", folder / "fleet.mcap", session, qubots, heartbeats)  # type: ignore[arg-type]
            f.start_mainframe()
            yield f
            sub.undeclare()
            mute.undeclare()
    finally:
        procs.close()


@pytest.fixture
def fleet(module_fleet: Fleet) -> Iterator[Fleet]:
    """The module's fleet, left whole and idle after each test (a test that failed halfway
    must not leave its work or its damage to the next): held tasks are canceled, a dead
    qubot or mainframe is started again."""
    f = module_fleet
    yield f
    for i, (q, start) in enumerate(QUBOTS.items()):
        if not f.qubots[q].alive():
            f.qubots[q] = start_qubot(f.procs, f.router, q, start, i)
            f.qubots[q].wait_for(f"qubot {q} ready", timeout=60)
    if not f.mainframe.alive():
        f.start_mainframe()
    listing = rpc.call(f.session, KEYS.mainframe_tasks, m.TaskList, timeout=5)
    for rec in listing.tasks:
        if rec.state in ("assigned", "underway"):
            rpc.call(f.session, KEYS.mainframe_cancel(rec.task_id), m.TaskRecord, timeout=5)


def test_ten_navigate_tasks_complete_and_the_ledger_holds_each_once(fleet: Fleet) -> None:
    recs = [fleet.submit(goal, request_id=f"ten-{i}") for i, goal in enumerate(GOALS)]
    assert len({r.task_id for r in recs}) == 10
    finals = [fleet.wait(r.task_id, m.FINAL_STATES, timeout=60) for r in recs]
    for goal, rec in zip(GOALS, finals):
        assert rec.state == "completed", rec.history
        assert tuple(rec.result["cell"]) == goal
        assert [s.state for s in rec.history] == ["queued", "assigned", "underway", "completed"]
    assert len({r.qubot for r in finals}) >= 2  # the auction spread the work
    with sqlite3.connect(f"file:{fleet.db}?mode=ro", uri=True) as db:
        rows = db.execute("SELECT task_id, request_id, state FROM tasks WHERE request_id LIKE 'ten-%'").fetchall()
    assert sorted(r[0] for r in rows) == sorted(r.task_id for r in recs)
    assert len({r[1] for r in rows}) == 10 and {r[2] for r in rows} == {"completed"}


def test_repeated_request_id_returns_the_same_task(fleet: Fleet) -> None:
    first = fleet.submit((0, 4), request_id="same-request", qubot="q99")
    again = fleet.submit((0, 4), request_id="same-request", qubot="q99")
    assert again.task_id == first.task_id and again.params.model_dump(exclude_defaults=True) == {"goal": (0, 4)}
    with pytest.raises(rpc.RequestError) as err:  # another body under the same id (issue 15)
        fleet.submit((5, 5), request_id="same-request")
    assert err.value.error == "request-id-reused" and first.task_id in str(err.value.detail)
    listing = rpc.call(fleet.session, KEYS.mainframe_tasks, m.TaskList, timeout=5)
    assert [t.task_id for t in listing.tasks if t.request_id == "same-request"] == [first.task_id]
    fleet.session.get(KEYS.mainframe_cancel(first.task_id))


def test_priorities_are_honoured(fleet: Fleet) -> None:
    blocker = fleet.submit(fleet.far_corner("q03"), qubot="q03")
    fleet.wait(blocker.task_id, {"assigned", "underway"})
    low = fleet.submit((0, 5), priority=1, qubot="q03")
    high = fleet.submit((0, 7), priority=9, qubot="q03")
    mid = fleet.submit((0, 6), priority=5, qubot="q03")
    assert fleet.get(low.task_id).state == "queued"  # q03 is still busy with the blocker
    started = {}
    for rec in (low, high, mid):
        final = fleet.wait(rec.task_id, m.FINAL_STATES, timeout=40)
        assert final.state == "completed"
        started[rec.task_id] = next(s.stamp_ns for s in final.history if s.state == "assigned")
    assert started[high.task_id] < started[mid.task_id] < started[low.task_id]


def test_cancel_a_queued_and_an_underway_task(fleet: Fleet) -> None:
    queued = fleet.submit((0, 2), qubot="q99")  # a qubot that never bids: it waits
    canceled = rpc.call(fleet.session, KEYS.mainframe_cancel(queued.task_id), m.TaskRecord, timeout=5)
    assert canceled.state == "canceled" and [s.state for s in canceled.history] == ["queued", "canceled"]

    events: list[m.TaskEvent] = []
    sub = fleet.session.declare_subscriber(
        KEYS.qubot_event("q01"), lambda s: events.append(m.TaskEvent.model_validate_json(s.payload.to_bytes()))
    )
    goal = fleet.far_corner("q01")
    busy = fleet.submit(goal, qubot="q01")
    fleet.wait(busy.task_id, {"underway"})
    rec = rpc.call(fleet.session, KEYS.mainframe_cancel(busy.task_id), m.TaskRecord, timeout=5)
    assert rec.state == "canceled"
    wait_until(
        lambda: any(e.task_id == busy.task_id and e.event == "canceled" for e in events), 10, "q01 reporting the cancel"
    )
    sub.undeclare()
    assert not any(e.task_id == busy.task_id and e.event == "completed" for e in events)
    assert fleet.qubot_cell("q01") != goal
    assert fleet.get(busy.task_id).state == "canceled"
    # q01 is free again: a new task for it completes.
    assert fleet.wait(fleet.submit((6, 0), qubot="q01").task_id, m.FINAL_STATES).state == "completed"


def test_cli_submit_wait_list_show_cancel_status(fleet: Fleet) -> None:
    out = cli(fleet, "task", "submit", "navigate", "--goal", "12,5", "--wait", "--json")
    assert out.returncode == 0, out.stderr
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    final = m.TaskRecord.model_validate(lines[-1])
    assert final.state == "completed" and final.result["cell"] == [12, 5]

    out = cli(fleet, "task", "list", "--json", "--state", "completed")
    assert out.returncode == 0, out.stderr
    listing = m.TaskList.model_validate_json(out.stdout)
    assert final.task_id in {t.task_id for t in listing.tasks} and {t.state for t in listing.tasks} == {"completed"}

    out = cli(fleet, "task", "show", final.task_id)
    assert out.returncode == 0 and f"task      {final.task_id}" in out.stdout and "completed" in out.stdout, out
    assert "history" in out.stdout and "won by" in out.stdout

    out = cli(fleet, "task", "submit", "navigate", "--goal", "0,1", "--qubot", "q99", "--json")
    waiting = m.TaskRecord.model_validate_json(out.stdout)
    out = cli(fleet, "task", "cancel", waiting.task_id, "--json")
    assert out.returncode == 0 and m.TaskRecord.model_validate_json(out.stdout).state == "canceled", out
    out = cli(fleet, "task", "cancel", waiting.task_id)
    assert out.returncode == 0 and "already canceled" in out.stdout, out

    out = cli(fleet, "task", "show", "t9999")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and "unknown-task" in out.stderr, out.stderr

    out = cli(fleet, "status", "--json")
    assert out.returncode == 0, out.stderr
    snap = json.loads(out.stdout)
    assert {q["id"] for q in snap["qubots"] if q["alive"]} - {"q99"} == set(QUBOTS)  # q99: the test's mute token
    # this test completed one task itself (the one submitted with --wait)
    assert snap["mainframe"]["tasks"]["completed"] >= 1 and snap["mainframe"]["recorder"]["messages"] > 0


def test_bad_input_is_refused_counted_and_does_not_stop_the_mainframe(fleet: Fleet) -> None:
    replies = rpc.query(fleet.session, KEYS.mainframe_submit, m.TaskRecord, timeout=3)
    assert replies and replies[0].error is not None and replies[0].error.error == "empty"
    bad = list(fleet.session.get(KEYS.mainframe_submit, payload=b'{"request_id": "x", "kind": "fly"}', timeout=3))
    assert bad and bad[0].err is not None
    for params in ("state=sleeping", "limit=0", "colour=red"):
        replies = rpc.query(fleet.session, KEYS.mainframe_tasks + "?" + params, m.TaskList, timeout=3)
        assert replies[0].error is not None and replies[0].error.error == "bad-parameter", params
    # `limit` keeps the newest: first three tasks of this test's own (each to its qubot's cell) finish
    mine = [fleet.submit(fleet.qubot_cell(q), qubot=q).task_id for q in QUBOTS]
    assert {fleet.wait(t, m.FINAL_STATES).state for t in mine} == {"completed"}
    latest = rpc.call(fleet.session, KEYS.mainframe_tasks + "?state=completed;limit=2", m.TaskList, timeout=3)
    everything = rpc.call(fleet.session, KEYS.mainframe_tasks + "?state=completed", m.TaskList, timeout=3)
    assert len(everything.tasks) >= 3
    assert [t.task_id for t in latest.tasks] == [t.task_id for t in everything.tasks][-2:]
    assert wait_matching(fleet.session, KEYS.qubot_event("q02"), "subscriber", timeout=10)  # the mainframe's
    fleet.session.put(KEYS.qubot_event("q02"), b"not json")

    def counted(st: m.MainframeState) -> bool:
        r = st.rejected
        return all(r.get(reason, 0) >= 1 for reason in ("empty", "schema", "bad-parameter", "bad-event"))

    fleet.wait_heartbeat(counted, "every bad input counted in the mainframe's heartbeat", timeout=10)
    assert fleet.mainframe.alive() and fleet.submit((0, 1), qubot="q99").state == "queued"  # still serving


def test_restart_resumes_queued_and_catches_up_with_finished_work(fleet: Fleet) -> None:
    waiting = fleet.submit((0, 8), qubot="q99")
    events: list[m.TaskEvent] = []
    sub = fleet.session.declare_subscriber(
        KEYS.qubot_event("q02"), lambda s: events.append(m.TaskEvent.model_validate_json(s.payload.to_bytes()))
    )
    # a task that needs no cell (a qubot cannot move without the traffic schedule), long
    # enough to still run when the mainframe has stopped
    held = fleet.submit(kind="learn", params={"algorithm": "q-learning", "episodes": 400}, qubot="q02")
    fleet.wait(held.task_id, {"underway"})
    fleet.mainframe.signal(signal.SIGTERM)
    assert fleet.mainframe.wait_exit(15) == 0
    # the qubot finishes while no mainframe listens
    wait_until(lambda: any(e.task_id == held.task_id and e.event == "completed" for e in events), 20, "q02 done")
    sub.undeclare()
    fleet.start_mainframe()
    assert fleet.wait(held.task_id, {"completed"}, timeout=15).result is not None
    assert fleet.get(waiting.task_id).state == "queued"
    fresh = fleet.submit((0, 1), qubot="q99")
    assert fresh.task_id not in {waiting.task_id, held.task_id}
    assert number(fresh.task_id) > number(held.task_id)  # type: ignore[operator]
    assert fresh.task_id.split("-")[1] == held.task_id.split("-")[1]  # the same ledger, the same epoch


def test_a_stopped_mainframe_s_recording_is_finished_and_complete(fleet: Fleet) -> None:
    from mcap.reader import make_reader
    from recorder_harness import flushed_counts

    fleet.restart_mainframe()  # a recording of this test's own: no other test's qubot restarts in it
    # it holds an auction (bids from every qubot) and an assignment to each
    auctioned = fleet.submit(fleet.qubot_cell("q01"))
    assert fleet.wait(auctioned.task_id, m.FINAL_STATES).state == "completed"
    pinned = [fleet.submit(fleet.qubot_cell(q), qubot=q).task_id for q in QUBOTS]
    assert {fleet.wait(t, m.FINAL_STATES).state for t in pinned} == {"completed"}
    # and more than 50 states of each qubot (5 s at 10 Hz): counted in the file while it is written
    wait_until(
        lambda: all(flushed_counts(fleet.record)[KEYS.qubot_state(q)] > 50 for q in QUBOTS), 30, "50 states each"
    )
    record = fleet.restart_mainframe()

    seqs: dict[str, list[int]] = {}
    channels_without_schema = []
    with open(record, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None  # finished: the summary section was written
        for channel in summary.channels.values():
            # Allowed without a schema: payloads that did not decode (the tests sent some).
            if channel.schema_id == 0 and not channel.topic.endswith("/undecodable"):
                channels_without_schema.append(channel.topic)
        for _schema, channel, message in reader.iter_messages(topics=[KEYS.qubot_state(q) for q in QUBOTS]):
            seqs.setdefault(channel.topic, []).append(json.loads(message.data)["seq"])
    assert not channels_without_schema
    assert "qf/default/exchange/query" in {c.topic for c in summary.channels.values()}  # one, not per key
    from qubot_fleet.recording.reader import Recording

    with Recording(str(record)) as rec:  # expanded back to one channel per key
        topics = {item.channel.topic for item in rec.messages()}
    for q in QUBOTS:  # the conversation the mainframe sent is in the file, beside the samples
        assert {
            f"{KEYS.qubot_bids(q)}/query",
            f"{KEYS.qubot_bids(q)}/reply",
            f"{KEYS.qubot_assign(q)}/query",
            f"{KEYS.qubot_assign(q)}/reply",
        } <= topics
    assert {f"{KEYS.mainframe_submit}/query", f"{KEYS.mainframe_submit}/reply", KEYS.mainframe_state} <= topics
    assert set(seqs) == {KEYS.qubot_state(q) for q in QUBOTS}
    for topic, got in seqs.items():
        assert got == list(range(got[0], got[0] + len(got))), f"gap in {topic}"
        assert len(got) > 50


def test_a_vanished_qubot_s_task_is_requeued_and_retried(fleet: Fleet) -> None:
    held = fleet.submit(fleet.far_corner("q03"), qubot="q03")
    fleet.wait(held.task_id, {"underway"})
    fleet.qubots["q03"].signal(signal.SIGKILL)  # no goodbye: only the token goes
    requeued = fleet.wait(held.task_id, {"queued"}, timeout=20)
    assert requeued.attempts == 1 and "q03 lost" in requeued.history[-1].note
    fleet.qubots["q03"] = start_qubot(fleet.procs, fleet.router, "q03", "6,12", seed=7)
    fleet.qubots["q03"].wait_for("qubot q03 ready", timeout=60)
    final = fleet.wait(held.task_id, m.FINAL_STATES, timeout=30)
    assert final.state == "completed" and final.attempts == 2
    assert [s.state for s in final.history] == [
        "queued",
        "assigned",
        "underway",
        "queued",
        "assigned",
        "underway",
        "completed",
    ]


def test_a_burst_to_the_idle_fleet_is_priced_in_one_round_and_matched(fleet: Fleet) -> None:
    """Issue 20's batch auctions: three tasks submitted at once, each to the cell where one
    qubot stands, are matched at least total cost: each to the qubot already there, cost 0.
    Those that reach the mainframe together are priced in one round; one that arrives
    while a round is open is priced as soon as that round ends (a burst never waits to
    fill), so how many rounds it takes is the arrivals' timing, printed, not asserted
    (the pure tests in test_dispatcher_batch.py pin the rounds down)."""
    from concurrent.futures import ThreadPoolExecutor

    where = {q: fleet.qubot_cell(q) for q in QUBOTS}
    if len(set(where.values())) < len(where):  # earlier tests left two on one cell: send them home
        for q, home in QUBOTS.items():
            goal = tuple(int(x) for x in home.split(","))
            done = fleet.wait(fleet.submit(goal, qubot=q).task_id, m.FINAL_STATES, timeout=40)
            assert done.state == "completed", done.history
        where = {q: fleet.qubot_cell(q) for q in QUBOTS}
    assert len(set(where.values())) == len(where)  # the fleet's qubots stand on distinct cells
    with ThreadPoolExecutor(len(where)) as pool:
        recs = list(pool.map(lambda goal: fleet.submit(goal), where.values()))
    finals = {q: fleet.wait(r.task_id, m.FINAL_STATES, timeout=40) for q, r in zip(where, recs)}
    notes = []
    for q, rec in finals.items():
        assert rec.state == "completed", rec.history
        award = next(s for s in rec.history if s.state == "assigned")
        assert award.qubot == q and "at cost 0 " in (award.note or ""), award
        notes.append(award.note or "")
    print(f"\nawards: {notes}")
