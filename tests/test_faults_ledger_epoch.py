"""A mainframe started on a fresh ledger while the qubots kept running (real processes).

The qubots remember the (task id, attempt) pairs they ran, so that a restarted mainframe
re-sending an Assignment is answered as a duplicate. A fresh ledger mints ids its
qubots may have met under an older one: the new tasks must run, each at its own goal,
and never be answered with an older task's result.
"""

from __future__ import annotations

import signal
import sqlite3

import pytest
from conftest import Processes, Router
from faults_harness import get, mainframe_sees, observe, start_mainframe, start_qubot, submit, wait_task

from qubot_fleet.contract import messages as m

pytestmark = pytest.mark.slow

FIRST = [(0, 4), (4, 4), (4, 0)]
SECOND = [(8, 8), (8, 2), (2, 8)]


def run_batch(session: object, goals: list[tuple[int, int]], tag: str) -> list[m.TaskRecord]:
    subs = [submit(session, g, request_id=f"{tag}-{i}") for i, g in enumerate(goals)]
    return [wait_task(session, r.task_id, lambda x: x.state in m.FINAL_STATES, 60, "final") for r in subs]


def test_a_fresh_ledger_never_meets_an_old_task_id(procs: Processes, router: Router, session: object, tmp_path) -> None:
    heard, subs = observe(session)
    qubot = start_qubot(procs, "q01", "0,0", router.mesh_args, rate=20)
    qubot.wait_for("qubot q01 ready", timeout=60)
    mf = start_mainframe(procs, tmp_path / "a.db", router.mesh_args)
    mf.wait_for("mainframe ready", timeout=60)
    mainframe_sees(heard, {"q01"})
    old = run_batch(session, FIRST, "a")
    assert [r.state for r in old] == ["completed"] * 3
    mf.signal(signal.SIGTERM)
    mf.wait_exit(20)

    mf2 = start_mainframe(procs, tmp_path / "b.db", router.mesh_args, name="mainframe2")
    mf2.wait_for("mainframe ready", timeout=60)
    new = run_batch(session, SECOND, "b")
    assert not {r.task_id for r in new} & {r.task_id for r in old}, "a fresh ledger reused task ids"
    for rec, goal in zip(new, SECOND):
        assert rec.state == "completed", rec.history
        assert tuple(rec.result["cell"]) == goal, f"{rec.task_id} came back with another task's result: {rec.result}"
    ran = {e.task_id for e in heard.task_events() if e.event == "started"}
    assert {r.task_id for r in new} <= ran, "a new task was acknowledged as a duplicate and never ran"
    assert not any("(duplicate)" in line for line in qubot.lines())

    # The epoch is the ledger's: a restart on the same file keeps its ids and numbering.
    mf2.signal(signal.SIGTERM)
    mf2.wait_exit(20)
    epoch = sqlite3.connect(tmp_path / "b.db").execute("SELECT value FROM meta WHERE key='epoch'").fetchone()[0]
    assert all(r.task_id.endswith(f"-{epoch}") for r in new)
    mf3 = start_mainframe(procs, tmp_path / "b.db", router.mesh_args, name="mainframe3")
    mf3.wait_for("mainframe ready", timeout=60)
    more = submit(session, (7, 7), request_id="b-more")  # a free cell: a wall is refused at submit
    assert more.task_id == f"t0004-{epoch}"
    assert get(session, "t0001").task_id == new[0].task_id  # the short form names this ledger's task
    for sub in subs:
        sub.undeclare()
