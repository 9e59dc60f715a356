"""The ledger against a real SQLite file: WAL, upserts in creation order, reopen, and a
restarted dispatcher resuming from it."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from qubot_fleet.contract.messages import Bid, TaskRecord, TaskRequest
from qubot_fleet.dispatch.actions import PublishRecord, QueryBids, SendAssignment
from qubot_fleet.dispatch.dispatcher import Dispatcher
from qubot_fleet.nodes.mainframe.ledger import Ledger, LedgerError
from qubot_fleet.tasks.params import LearnParams

T0 = 1_700_000_000_000_000_000


def req(rid: str, priority: int = 5) -> TaskRequest:
    return TaskRequest(request_id=rid, kind="navigate", params={"goal": [2, 3]}, priority=priority)


def run(d: Dispatcher, ledger: Ledger, actions) -> list:
    ledger.save([a.record for a in actions if isinstance(a, PublishRecord)])
    return actions


def test_wal_upsert_order_and_reopen(tmp_path: Path) -> None:
    path = tmp_path / "fleet.db"
    d = Dispatcher()
    with Ledger(path) as ledger:
        assert ledger.journal_mode.lower() == "wal"
        recs = []
        for i in range(5):
            rec, _, actions = d.submit(req(f"r{i}", priority=i % 3), T0 + i)
            run(d, ledger, actions)
            recs.append(rec)
        d.cancel(recs[2].task_id, T0 + 10)
        ledger.save([d.get(recs[2].task_id)])
        ledger.save([d.get(recs[2].task_id)])  # saving again is an update, not a second row
    with Ledger(path) as again:
        loaded = again.load()
        assert [r.task_id for r in loaded] == [r.task_id for r in recs]
        assert loaded[2].state == "canceled" and [s.state for s in loaded[2].history] == ["queued", "canceled"]
        assert again.count() == {"queued": 4, "canceled": 1}
        assert [r.task_id for r in again.load("canceled")] == [recs[2].task_id]
    rows = sqlite3.connect(path).execute("SELECT COUNT(*), COUNT(DISTINCT request_id) FROM tasks").fetchone()
    assert rows == (5, 5)


def test_committed_before_return_is_visible_to_another_process(tmp_path: Path) -> None:
    path = tmp_path / "fleet.db"
    d = Dispatcher()
    ledger = Ledger(path)
    rec, _, actions = d.submit(req("x"), T0)
    run(d, ledger, actions)
    # A separate process reads the file while this connection is still open.
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sqlite3,sys; print(sqlite3.connect(sys.argv[1]).execute("
            "'SELECT task_id, state FROM tasks').fetchall())",
            str(path),
        ],
        capture_output=True,
        text=True,
        timeout=20,
    )
    assert out.stdout.strip() == f"[('{rec.task_id}', 'queued')]"
    ledger.close()


def test_restart_resumes_from_the_file(tmp_path: Path) -> None:
    path = tmp_path / "fleet.db"
    d = Dispatcher()
    with Ledger(path) as ledger:
        run(d, ledger, d.qubot_appeared("q01", T0))
        held, _, actions = d.submit(req("held"), T0)
        run(d, ledger, actions)
        auction = next(a for a in actions if isinstance(a, QueryBids))
        run(d, ledger, d.bids_collected(auction.auction, [Bid(task_id=held.task_id, qubot="q01", cost=1.0)], T0 + 1))
        waiting, _, actions = d.submit(req("waiting"), T0 + 2)
        run(d, ledger, actions)
    d2 = Dispatcher()
    with Ledger(path) as ledger:
        run(d2, ledger, d2.restore(ledger.load(), T0 + 5))
        assert d2.get(held.task_id).state == "assigned" and d2.get(waiting.task_id).state == "queued"
        again, created, _ = d2.submit(req("held"), T0 + 6)
        assert not created and again.task_id == held.task_id
        actions = run(d2, ledger, d2.qubot_appeared("q01", T0 + 7))
        sends = [a for a in actions if isinstance(a, SendAssignment)]
        assert sends and sends[0].assignment.task.task_id == held.task_id and sends[0].assignment.attempt == 1
        assert not [a for a in actions if isinstance(a, QueryBids)]  # q01 is held by the re-checked task


def test_a_file_that_is_not_a_ledger_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "notes.db"
    bad.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(LedgerError, match="not a usable ledger"):
        Ledger(bad)
    with pytest.raises(LedgerError, match="folder does not exist"):
        Ledger(tmp_path / "missing" / "fleet.db")


V1_LEDGER = Path(__file__).parent / "data" / "ledger_v1.db"  # written by the v1 code: data/make_ledger_v1.py


def schema_of(path: Path) -> str:
    with sqlite3.connect(path) as db:
        return str(db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()[0])


def test_a_v1_ledger_is_migrated_on_open_with_its_pins(tmp_path: Path) -> None:
    path = tmp_path / "fleet.db"
    path.write_bytes(V1_LEDGER.read_bytes())
    (tmp_path / "fleet.db.v1").write_bytes(b"a file the user made")  # never overwritten
    assert schema_of(path) == "1"
    with Ledger(path) as ledger:
        assert ledger.migrated_from == 1 and ledger.backup == tmp_path / "fleet.db.v1.2"
        recs = {r.task_id: r for r in ledger.load()}
    assert {t: r.pinned for t, r in recs.items()} == {"t0001": "q02", "t0002": None, "t0003": "q01"}
    assert recs["t0002"].state == "assigned" and recs["t0002"].qubot == "q01"
    assert isinstance(recs["t0002"].params, LearnParams) and recs["t0002"].params.episodes == 50
    assert (tmp_path / "fleet.db.v1").read_bytes() == b"a file the user made"
    assert schema_of(tmp_path / "fleet.db.v1.2") == "1"  # the untouched copy
    with sqlite3.connect(path) as db:
        assert schema_of(path) == "2"
        rows = dict(db.execute("SELECT task_id, pinned FROM tasks").fetchall())
        assert rows == {"t0001": "q02", "t0002": None, "t0003": "q01"}
        raw = db.execute("SELECT record FROM tasks WHERE task_id='t0001'").fetchone()[0]
        assert '"pinned":"q02"' in raw  # written back as a version-2 record
    with Ledger(path) as again:  # opened again: nothing left to migrate
        assert again.migrated_from is None and again.get("t0001").pinned == "q02"
        d = Dispatcher()
        d.restore(again.load(), T0)
        actions = d.qubot_appeared("q01", T0 + 1) + d.qubot_appeared("q02", T0 + 2)
    auctions = [a for a in actions if isinstance(a, QueryBids)]
    assert [(a.tasks[0].task_id, a.qubots) for a in auctions] == [("t0001", ("q02",))]  # the pin still holds


def test_pinned_round_trips_through_the_wire_and_the_ledger(tmp_path: Path) -> None:
    d = Dispatcher()
    rec, _, _ = d.submit(TaskRequest(request_id="p", kind="navigate", params={"goal": [1, 1]}, qubot="q07"), T0)
    assert rec.pinned == "q07" and rec.history[0].qubot is None
    wire = TaskRecord.model_validate_json(rec.model_dump_json())
    assert wire == rec and wire.pinned == "q07"
    with Ledger(tmp_path / "fleet.db") as ledger:
        ledger.save([rec])
        assert ledger.get(rec.task_id) == rec
    free, _, _ = d.submit(TaskRequest(request_id="f", kind="navigate", params={"goal": [1, 1]}), T0 + 1)
    assert TaskRecord.model_validate_json(free.model_dump_json()).pinned is None
