"""Issue 14: the ledger on a full disk. It used to end the mainframe (`database or disk is
full` on a TaskEvent commit, then exit 1 with a traceback). Now, on a real 1 MiB tmpfs
filled up during a run: new submits are refused with the cause, lists and reads keep
working, commits are retried, and once space returns everything acknowledged completes.
Needs root (to mount the tmpfs), as CI has; skipped otherwise.
"""

from __future__ import annotations

import errno
import os
import subprocess
import uuid

import pytest
from conftest import Processes, start_router
from faults_harness import (
    KEYS,
    get,
    mainframe_sees,
    observe,
    start_mainframe,
    start_qubot,
    submit,
    wait_task,
    wait_until,
)

from qubot_fleet.contract import messages as m
from qubot_fleet.mesh import rpc
from qubot_fleet.mesh.session import MeshOptions, open_session

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="mounting a tmpfs needs root")

QUBOTS = {"q01": "0,0", "q02": "12,12"}
GOALS = [(0, 4), (12, 8), (0, 2), (12, 10)]


def fill(path: str) -> None:
    """Write until the device says ENOSPC."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL)
    try:
        while True:
            os.write(fd, b"\0" * 4096)
    except OSError as exc:
        if exc.errno != errno.ENOSPC:
            raise
    finally:
        os.close(fd)


def test_full_disk_refuses_submits_keeps_reads_and_resumes(procs: Processes, tmp_path) -> None:
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)], check=True)
    try:
        router = start_router(procs)
        client = ["-m", "client", *router.mesh_args]
        qubots = [start_qubot(procs, q, s, client, rate=20, seed=i) for i, (q, s) in enumerate(QUBOTS.items())]
        mf = start_mainframe(procs, disk / "fleet.db", router.mesh_args)
        with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
            heard, subs = observe(session)
            mf.wait_for("mainframe ready", timeout=60)
            for q, child in zip(QUBOTS, qubots):
                child.wait_for(f"qubot {q} ready", timeout=60)
            mainframe_sees(heard, set(QUBOTS))
            first = wait_task(session, submit(session, GOALS[0]).task_id, lambda r: r.state == "completed", 30, "done")

            acked = [submit(session, goal).task_id for goal in GOALS[1:3]]  # in flight as the disk fills
            fill(str(disk / "filler"))
            refusal: rpc.RequestError | None = None
            for i in range(60):
                try:
                    acked.append(submit(session, GOALS[i % len(GOALS)], timeout=10).task_id)
                except rpc.RequestError as exc:
                    refusal = exc
                    break
            assert refusal is not None, f"{len(acked)} submits taken on a full disk"
            print(f"\n{len(acked)} tasks acknowledged (2 before the disk filled), then refused: {refusal}")
            assert refusal.error == "ledger-full" and "full" in str(refusal.detail), refusal
            # reads keep working while the disk is full
            listing = rpc.call(session, KEYS.mainframe_tasks, m.TaskList, timeout=5)
            assert first.task_id in {t.task_id for t in listing.tasks}
            assert get(session, first.task_id).state == "completed"
            wait_until(lambda: bool(heard.mainframe_states()[-1].ledger.get("blocked")), 10, "status saying so")
            with pytest.raises(rpc.RequestError):  # still refused, with the same cause
                submit(session, GOALS[1], timeout=10)

            os.remove(disk / "filler")  # space returns
            for task_id in acked:
                rec = wait_task(session, task_id, lambda r: r.state in m.FINAL_STATES, 60, "final")
                assert rec.state == "completed", rec.history
            wait_until(lambda: not heard.mainframe_states()[-1].ledger.get("blocked"), 10, "status clear")
            again = submit(session, GOALS[2], request_id=uuid.uuid4().hex, timeout=10)
            assert (
                wait_task(session, again.task_id, lambda r: r.state in m.FINAL_STATES, 30, "final").state == "completed"
            )
            # The refused submit never ran: only acknowledged tasks were started by a qubot.
            started = {e.task_id for e in heard.task_events() if e.event == "started"}
            assert started <= {first.task_id, *acked, again.task_id}, (
                f"refused but run: {started - {first.task_id, *acked, again.task_id}}"
            )
            assert mf.proc.poll() is None, mf.output()
            assert "Traceback" not in mf.output(), mf.output()
            for sub in subs:
                sub.undeclare()
        assert mf.stop() == 0
        records = {r.task_id: r for r in _ledger(disk / "fleet.db")}
        assert all(records[t].state == "completed" for t in acked), "an acknowledged task is not in the ledger"
    finally:
        procs.close()
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _ledger(path) -> list[m.TaskRecord]:
    from qubot_fleet.nodes.mainframe.ledger import Ledger

    with Ledger(path) as ledger:
        return ledger.load()
