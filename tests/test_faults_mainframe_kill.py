"""SIGKILL the mainframe mid-run and start it again on the same ledger (real processes).

What must hold: every submitted task is accounted for in the restarted mainframe and
ends completed (none lost); on the wire, each task was completed by exactly one
(qubot, attempt) execution (none run twice: a repeated Assignment after the restart is
a duplicate the qubot only acknowledges); and the killed run's recording, which never
got its footer, recovers with `qubot-fleet replay recover` up to its last flush (the
recorder flushes every 0.5 s, so well under a second of traffic is lost).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, Processes, Router, wait_until
from faults_harness import KEYS, completions, get, mainframe_sees, observe, start_mainframe, start_qubot, submit

from qubot_fleet.contract import messages as m
from qubot_fleet.mesh import rpc

pytestmark = pytest.mark.slow

QUBOTS = {"q01": "0,0", "q02": "12,12", "q03": "0,12"}
GOALS = [(0, 6), (12, 6), (6, 0), (6, 12), (0, 3), (12, 9), (4, 0), (8, 12), (0, 9), (12, 3), (12, 0), (0, 0)]


def last_log_time_ns(path: str) -> tuple[int, int]:
    """(messages, latest log_time) of a valid MCAP file."""
    from mcap.reader import make_reader

    count, latest = 0, 0
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            count += 1
            latest = max(latest, message.log_time)
    return count, latest


def test_killed_mainframe_restarts_on_its_ledger_losing_and_repeating_nothing(
    procs: Processes, router: Router, session: object, tmp_path
) -> None:
    heard, subs = observe(session)
    db, first, second = tmp_path / "fleet.db", tmp_path / "run1.mcap", tmp_path / "run2.mcap"
    qubots = [
        # traffic off: the qubots must finish tasks while no mainframe runs, and a qubot on the
        # traffic schedule does not move without it (test_traffic_fleet kills a mainframe with it on)
        start_qubot(procs, q, start, router.mesh_args, rate=8, seed=i, extra=["--traffic", "off"])
        for i, (q, start) in enumerate(QUBOTS.items())
    ]
    mf = start_mainframe(procs, db, router.mesh_args, record=first)
    mf.wait_for("mainframe ready", timeout=60)
    for q, child in zip(QUBOTS, qubots):
        child.wait_for(f"qubot {q} ready", timeout=60)
    mainframe_sees(heard, set(QUBOTS))

    submitted = [submit(session, goal, request_id=f"mk-{i}") for i, goal in enumerate(GOALS)]
    ids = {r.task_id for r in submitted}

    def mixed() -> dict[str, str] | None:  # kill while work is both done and in hand
        states = {r.task_id: r.state for _, r in heard.task_records()}
        done = sum(s == "completed" for s in states.values())
        return states if done >= 2 and any(s == "underway" for s in states.values()) else None

    at_kill = wait_until(mixed, 30, lambda: f"a mix of completed and underway tasks: {mixed()}")
    kill_wall_ns = time.time_ns()
    mf.signal(signal.SIGKILL)
    mf.wait_exit(5)
    # the qubots carry on alone: a task that was in hand finishes while nobody listens
    in_hand = {t for t, s in at_kill.items() if s != "completed"}
    wait_until(
        lambda: any(e.event == "completed" and e.task_id in in_hand for e in heard.task_events()),
        30,
        "a task in hand at the kill completed without a mainframe",
    )

    mf2 = start_mainframe(procs, db, router.mesh_args, record=second, name="mainframe2")
    mf2.wait_for("mainframe ready", timeout=60)
    finals: dict[str, m.TaskRecord] = {}

    def all_final() -> bool:
        finals.update({t: get(session, t) for t in sorted(ids)})
        return all(r.state in m.FINAL_STATES for r in finals.values())

    wait_until(all_final, 90, lambda: f"every task final: {[(t, r.state) for t, r in finals.items()]}")

    # None lost: the restarted mainframe holds every task, each completed at its goal.
    listed = rpc.call(session, KEYS.mainframe_tasks, m.TaskList, timeout=5)
    assert {r.task_id for r in listed.tasks} == ids
    for req, goal in zip(submitted, GOALS):
        rec = finals[req.task_id]
        assert rec.state == "completed", rec.history
        assert tuple(rec.result["cell"]) == goal
    # None run twice: one execution completed each task (the qubots' own events say so).
    done = completions(heard.task_events())
    assert set(done) == ids
    twice = {t: e for t, e in done.items() if len(e) != 1}
    assert not twice, twice
    for t, executions in done.items():
        ((qubot, attempt),) = executions
        assert (finals[t].qubot, finals[t].attempts) == (qubot, attempt)
    print(
        f"\nkilled with {sorted(at_kill.values())} of {len(ids)} tasks; "
        f"all {len(ids)} completed once after the restart; mainframe log: "
        + "; ".join(line for line in mf2.lines() if "resumed" in line or "re-checking" in line)[:400]
    )

    # The killed run's recording: unfinished, recovered up to its last flush.
    out = tmp_path / "run1-recovered.mcap"
    res = subprocess.run(
        [sys.executable, "-m", "qubot_fleet", "replay", "recover", str(first), str(out)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=str(ROOT),
    )
    assert res.returncode in (0, 1), res.stderr
    assert "recovered" in res.stdout, res.stdout
    count, latest = last_log_time_ns(str(out))
    lost_s = (kill_wall_ns - latest) / 1e9
    print(
        f"recording of the killed run: {count} messages recovered; last one {lost_s * 1000:.0f} ms before the kill "
        f"({res.stdout.strip()})"
    )
    assert count > 100
    # The recorder's flusher closes a chunk every 0.5 s and 3 qubots publish 8 states/s
    # each: at most ~0.5 s is unflushed; 1.5 s leaves margin for a loaded machine.
    assert -0.5 < lost_s < 1.5
    for sub in subs:
        sub.undeclare()
