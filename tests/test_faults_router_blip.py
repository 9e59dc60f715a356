"""Issue 14, break 4: a router restart used to cost every task in flight an attempt and run
it twice (with the qubots as clients, as `launch` runs them, a 3 s outage requeued all
three tasks under way, and completions sent during the outage were lost). Now a token
that goes while the mainframe's own link is down holds its attempt (re-checked with the
same Assignment when the token returns), and qubots put their final events again until
the mainframe's record shows them. Here: three long tasks under way, the router SIGKILLed
for 3 s and started again on the same port; every task completes with attempts == 1,
each run once (from the qubots' own events).
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from conftest import Processes, free_port, start_router
from faults_harness import completions, mainframe_sees, observe, start_mainframe, start_qubot, submit, wait_task

from qubot_fleet.contract import messages as m
from qubot_fleet.mesh.session import MeshOptions, open_session

pytestmark = [pytest.mark.slow, pytest.mark.long]

QUBOTS = {"q01": "0,0", "q02": "12,12", "q03": "0,12"}
GOALS = {"q01": (12, 12), "q02": (0, 0), "q03": (12, 0)}  # 24, 24 and 24 moves: several seconds at 5 Hz


def test_a_3_s_router_outage_costs_no_attempt_and_runs_nothing_twice(procs: Processes, tmp_path) -> None:
    port = free_port()
    router = start_router(procs, port)
    client = ["-m", "client", *router.mesh_args]
    qubots = [start_qubot(procs, q, s, client, rate=5, seed=i) for i, (q, s) in enumerate(QUBOTS.items())]
    mf = start_mainframe(procs, tmp_path / "fleet.db", router.mesh_args)  # a peer, as `launch` runs it
    with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
        heard, subs = observe(session)
        mf.wait_for("mainframe ready", timeout=60)
        for q, child in zip(QUBOTS, qubots):
            child.wait_for(f"qubot {q} ready", timeout=60)
        mainframe_sees(heard, set(QUBOTS))
        tasks = [submit(session, goal, qubot=q).task_id for q, goal in GOALS.items()]
        for t in tasks:
            wait_task(session, t, lambda r: r.state == "underway", 20, "underway")

        os.killpg(router.child.proc.pid, signal.SIGKILL)
        router.child.proc.wait(5)
        time.sleep(3.0)  # the outage itself (a fault's length, not a wait for anything)
        start_router(procs, port)

        done = [wait_task(session, t, lambda r: r.state in m.FINAL_STATES, 60, "final") for t in tasks]
        for rec in done:
            assert rec.state == "completed" and rec.attempts == 1, [(s.state, s.attempt, s.note) for s in rec.history]
        runs = completions(heard.task_events())
        for t in tasks:
            assert len(runs.get(t, set())) <= 1, f"{t} ran twice: {runs[t]}"
        print(f"\n{len(done)} tasks through a 3 s router outage: attempts {[r.attempts for r in done]}")
        for p in (mf, *qubots):
            assert p.proc.poll() is None, f"{p.name} died:\n{p.output()}"
        for sub in subs:
            sub.undeclare()
