"""The traffic protocol across real processes: qubots on a ring corridor one cell wide.

Four qubot processes, a router and a recording mainframe, on `two_routes` (a ring one
cell wide): head-on meetings in the corridor, a qubot SIGKILLed where it stands, an
operator's clear, and a mainframe SIGKILLed and restarted on the same ledger. The MCAP
is then read twice, by `replay check` and by an independent reader of its state
messages (tests/mcap_intervals.py), and both must find no shared cell and no swap.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
from conftest import Processes, Router, run_cli, wait_until
from faults_harness import get, start_mainframe, start_qubot, submit, submit_request, wait_task
from mcap_intervals import conflicts

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.contract.traffic import TrafficTable
from qubot_fleet.mesh import rpc

pytestmark = [pytest.mark.slow, pytest.mark.long]

KEYS = Keys("default")
MAP = ["--map", "two_routes"]


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    """A `qubot-fleet` command that opens a session: its own process."""
    return subprocess.run([sys.executable, "-m", "qubot_fleet", *args], capture_output=True, text=True, timeout=60)


def table(session: object) -> TrafficTable:
    return rpc.call(session, KEYS.mainframe_traffic_table, TrafficTable, timeout=5)


def holder(session: object, qubot: str) -> object:
    return next((h for h in table(session).holders if h.qubot == qubot), None)


def rebuilt(session: object, qubots: tuple[str, ...]) -> bool:
    """The restarted mainframe's table holds these qubots (no reply yet: not yet)."""
    try:
        held = {h.qubot for h in table(session).holders}
    except rpc.NoReply:
        return False  # its queryable not yet known to the router, or still starting
    return set(qubots) <= held


def qubot(procs: Processes, qid: str, start: str, router: Router, tmp_path: object, seed: int) -> object:
    child = start_qubot(
        procs, qid, start, [*router.mesh_args, *MAP, "--position-file", f"{tmp_path}/{qid}.pos"], seed=seed
    )
    return child


def test_a_crowded_corridor_keeps_the_rules_through_a_kill_a_clear_and_a_restart(
    procs: Processes, router: Router, session: object, tmp_path
) -> None:
    db, rec = tmp_path / "fleet.db", tmp_path / "fleet.mcap"
    mf = start_mainframe(procs, db, router.mesh_args, record=rec, extra=MAP)
    starts = {"q01": "1,2", "q02": "1,12", "q03": "7,2", "q04": "7,12"}
    kids = {q: qubot(procs, q, s, router, tmp_path, i + 1) for i, (q, s) in enumerate(starts.items())}
    for child, text in [(mf, "mainframe ready"), *((c, f"qubot {q} ready") for q, c in kids.items())]:
        child.wait_for(text, timeout=60)
    wait_until(lambda: len(table(session).holders) == 4, 20, "all four qubots on the schedule")

    # everyone to the far end of its own corridor: two head-on meetings in one-cell corridors
    goals = {"q01": (1, 12), "q02": (1, 2), "q03": (7, 12), "q04": (7, 2)}
    ids = {q: submit(session, g, qubot=q).task_id for q, g in goals.items()}
    finals = {q: wait_task(session, t, lambda r: r.state in m.FINAL_STATES, 90, f"{q} final") for q, t in ids.items()}
    assert all(r.state == "completed" for r in finals.values()), {q: (r.state, r.error) for q, r in finals.items()}
    assert sum(int(r.result["waits"]) for r in finals.values()) > 0  # they met, and waited
    counts = table(session).counts
    assert counts["deadlocks"] > 0 and counts["directives"] > 0 and counts["ungranted-moves"] == 0

    # q03 dies where it stands: its cell stays blocked, and a goal on it fails with the reason
    dead_cell = tuple(holder(session, "q03").cell)  # type: ignore[attr-defined]
    kids["q03"].signal(signal.SIGKILL)
    wait_until(lambda: holder(session, "q03").status == "gone", 20, "q03 gone on the schedule")  # type: ignore[attr-defined]
    req = m.TaskRequest(
        request_id="onto-dead", kind="navigate", params={"goal": list(dead_cell), "patience": 2.0}, qubot="q04"
    )
    t = submit_request(session, req)
    failed = wait_task(session, t.task_id, lambda r: r.state in m.FINAL_STATES, 60, "blocked goal final")
    assert failed.state == "failed" and "q03 (gone)" in (failed.error or ""), failed.error

    # the mainframe dies and comes back on the same ledger: q03's cell is still held
    mf.signal(signal.SIGKILL)
    mf.wait_exit(10)
    mf2 = start_mainframe(procs, db, router.mesh_args, record=tmp_path / "fleet2.mcap", extra=MAP, name="mainframe2")
    mf2.wait_for("mainframe ready", timeout=60)
    wait_until(lambda: holder(session, "q03") is not None and holder(session, "q01") is not None, 20, "table rebuilt")
    assert tuple(holder(session, "q03").cell) == dead_cell  # type: ignore[attr-defined]

    # an operator clears q03; the cell can be reached again
    cleared = cli("traffic", "clear", "q03", *router.mesh_args)
    assert cleared.returncode == 0, cleared.stderr
    refused = cli("traffic", "clear", "q01", *router.mesh_args)
    assert refused.returncode == 2 and "alive" in refused.stderr, refused.stderr
    again = submit(session, dead_cell, qubot="q04")
    done = wait_task(session, again.task_id, lambda r: r.state in m.FINAL_STATES, 60, "cleared goal final")
    assert done.state == "completed", done.error
    assert get(session, again.task_id).result["cell"] == list(dead_cell)

    mf2.signal(signal.SIGINT)  # the recording is finished on the way out
    mf2.wait_exit(20)
    for path in (rec, tmp_path / "fleet2.mcap"):
        check = run_cli("replay", "check", str(path), "--json")
        assert check.returncode == 0, check.stdout[-2000:]
        report = json.loads(check.stdout)
        assert report["vertex_conflicts"] == [] and report["swaps"] == []
        independent = conflicts(str(path))
        assert independent["vertex"] == [] and independent["swaps"] == [], independent
    print(f"\ntraffic counters: {counts}", file=sys.stderr)
