"""Issue 15's findings against a real fleet: a router, qnet with an eavesdropper on
q01 -> q02, a mainframe and three qubots, each its own process, started once for the module;
the CLI runs as a subprocess like a user's. Each test is one numbered finding; each uses its
own tasks and cancels what it leaves running, so the order does not matter.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, Processes, Router, start_router
from faults_harness import submit_request

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc

pytestmark = [pytest.mark.slow, pytest.mark.long]
KEYS = Keys("default")
QUBOTS = ("q01", "q02", "q03")


@dataclass
class Fleet:
    procs: Processes
    router: Router
    session: Any
    record: Path

    def cli(self, *args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "qubot_fleet", *args, *self.router.mesh_args],
            capture_output=True,
            text=True,
            timeout=timeout,
            cwd=str(ROOT),
        )

    def submit(self, kind: str, params: dict[str, Any], qubot: str | None = None) -> Any:
        req = m.TaskRequest(request_id=uuid.uuid4().hex, kind=kind, params=params, qubot=qubot)
        return submit_request(self.session, req)

    def get(self, task_id: str) -> m.TaskRecord:
        return rpc.call(self.session, KEYS.mainframe_task(task_id), m.TaskRecord, timeout=5)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleet]:
    from qubot_fleet.mesh.session import MeshOptions, open_session

    procs = Processes()
    tmp: Path = tmp_path_factory.mktemp("trust")
    try:
        router = start_router(procs)
        mesh = router.mesh_args
        qnet = procs.start("qnet", "--seed", "4", "--eavesdrop", "q01,q02", *mesh, name="qnet")
        record = tmp / "fleet.mcap"
        mainframe = procs.start(
            "mainframe", "--db", str(tmp / "fleet.db"), "--record", str(record), "--map", "rooms_with_corridor", *mesh
        )
        from qubot_fleet.ops.lab import write_qkd_secrets

        secret = str(write_qkd_secrets(tmp / "qkd-secrets.json", list(QUBOTS)))  # BB84 is authenticated
        qubots = [
            procs.start(
                "qubot", "--id", q, "--rate", "50", "--seed", str(20 + i), "--qkd-secret", secret, *mesh, name=q
            )
            for i, q in enumerate(QUBOTS)
        ]
        qnet.wait_for("qnet ready", timeout=30)
        mainframe.wait_for("mainframe ready", timeout=30)
        for q, child in zip(QUBOTS, qubots):
            child.wait_for(f"qubot {q} ready", timeout=30)
        with open_session(MeshOptions(mode="client", connect=[router.endpoint])) as session:
            deadline = time.monotonic() + 20  # the mainframe sees every qubot's token and state
            while time.monotonic() < deadline and not _alive(session) >= set(QUBOTS):
                time.sleep(0.2)  # polling a condition with a deadline
            yield Fleet(procs, router, session, record)
    finally:
        procs.close()


def _alive(session: Any) -> set[str]:
    """Qubots the mainframe counts alive, from its heartbeat."""
    from qubot_fleet.contract.codec import decode, to_bytes

    got: list[m.MainframeState] = []
    sub = session.declare_subscriber(
        KEYS.mainframe_state, lambda s: got.append(decode(to_bytes(s.payload), m.MainframeState))
    )
    try:
        deadline = time.monotonic() + 3
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        sub.undeclare()
    return set(got[-1].qubots) if got else set()


def test_1_a_task_naming_a_peer_runs_at_once(fleet: Fleet) -> None:
    """It live-locked: the peer bid, won the tie, refused, 49 attempts in 15 s."""
    t0 = time.monotonic()
    out = fleet.cli("task", "submit", "teleport", "--peer", "q01", "--state", "1", "0", "--wait", "--json")
    took = time.monotonic() - t0
    assert out.returncode == 0, (out.stdout, out.stderr)
    final = m.TaskRecord.model_validate_json(out.stdout.strip().splitlines()[-1])
    assert final.state == "completed" and final.qubot in ("q02", "q03") and final.attempts <= 2, final
    assert took < 10, f"took {took:.1f} s"


def test_2_an_eavesdropped_qkd_fails_and_wait_exits_1(fleet: Fleet) -> None:
    """It ended `completed`, exit 0, with `aborted: true` cut out of the line."""
    out = fleet.cli("task", "submit", "qkd", "--peer", "q02", "--qubot", "q01", "--bits", "2048", "--wait")
    assert out.returncode == 1, (out.stdout, out.stderr)
    assert "failed" in out.stdout and "eavesdropper suspected, no key" in out.stdout, out.stdout
    task_id = out.stdout.split()[0]
    shown = fleet.cli("task", "show", task_id)
    assert shown.returncode == 1 and "QBER" in shown.stdout and '"aborted": true' in shown.stdout, shown.stdout


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["navigate", "--goal", "20,20"], "off the 13x13 map"),
        (["navigate", "--goal", "1,1"], "is a wall"),
        (["navigate", "--goal", "99999999999999999999,1"], "off the"),
        (["learn", "--start", "20,20"], "start [20, 20] is off"),
        (["survey", "--cells", "1,1;1,2"], "no cell of the survey"),
        (["navigate", "--goal", "0,0", "--qubot", "q99"], "qubot q99 is not alive"),
        (["qkd", "--peer", "q99"], "peer q99 is not alive"),
        (["teleport", "--peer", "q02", "--qubot", "q02", "--state", "1", "0"], "is the qubot the task is pinned to"),
    ],
)
def test_3_what_cannot_run_is_refused_at_submit(fleet: Fleet, argv: list[str], needle: str) -> None:
    """They were accepted (exit 0) and failed ~10 s later, or stayed queued for ever."""
    out = fleet.cli("task", "submit", *argv)
    assert out.returncode == 2 and out.stdout == "", (out.stdout, out.stderr)
    assert needle in out.stderr and out.stderr.count("\n") == 1, out.stderr


def test_3_an_off_map_goal_is_refused_within_one_round_trip(fleet: Fleet) -> None:
    req = m.TaskRequest(request_id=uuid.uuid4().hex, kind="navigate", params={"goal": [20, 20]})
    t0 = time.monotonic()
    with pytest.raises(rpc.RequestError) as err:
        submit_request(fleet.session, req)
    assert time.monotonic() - t0 < 1.0 and err.value.error == "cannot-run"


def test_4_a_reused_request_id_with_another_body_is_an_error(fleet: Fleet) -> None:
    """It silently returned the old task, exit 0."""
    rid = f"trust-{uuid.uuid4().hex[:8]}"
    first = fleet.cli("task", "submit", "navigate", "--goal", "0,0", "--request-id", rid, "--json")
    assert first.returncode == 0, first.stderr
    task_id = m.TaskRecord.model_validate_json(first.stdout).task_id
    same = fleet.cli("task", "submit", "navigate", "--goal", "0,0", "--request-id", rid, "--json")
    assert same.returncode == 0 and m.TaskRecord.model_validate_json(same.stdout).task_id == task_id
    other = fleet.cli("task", "submit", "navigate", "--goal", "0,12", "--request-id", rid)
    assert other.returncode == 2 and task_id in other.stderr and "request-id-reused" in other.stderr, other.stderr


def test_5_ctrl_c_during_wait_says_how_to_cancel(fleet: Fleet) -> None:
    """It exited 130 silently; the task kept running with no hint."""
    rid = f"trust-{uuid.uuid4().hex[:8]}"
    child = fleet.procs.start(
        "task", "submit", "learn", "--episodes", "100000", "--request-id", rid, "--wait", *fleet.router.mesh_args
    )
    deadline, rec = time.monotonic() + 30, None
    while time.monotonic() < deadline:  # the task exists and is held: the CLI is waiting on it
        listing = rpc.call(fleet.session, KEYS.mainframe_tasks, m.TaskList, timeout=5)
        rec = next((t for t in listing.tasks if t.request_id == rid), None)
        if rec is not None and rec.state in ("assigned", "underway"):
            break
        time.sleep(0.1)  # polling a condition with a deadline
    assert rec is not None, child.output()
    child.signal(signal.SIGINT)
    assert child.proc.wait(15) == 130, child.output()
    said = child.output()
    assert f"qubot-fleet task cancel {rec.task_id}" in said and "keeps running" in said, said
    assert fleet.get(rec.task_id).state not in m.FINAL_STATES  # it really keeps running
    assert fleet.cli("task", "cancel", rec.task_id).returncode == 0


def test_retry_cancel_by_qubot_and_list_fields(fleet: Fleet) -> None:
    """The conveniences of Open-RMF's and ros2's tools: retry, cancel --qubot, --fields/--wide."""
    rec = fleet.submit("learn", {"episodes": 100000}, qubot="q03")
    assert fleet.cli("task", "cancel", rec.task_id).returncode == 0
    again = fleet.cli("task", "retry", rec.task_id, "--json")
    assert again.returncode == 0, again.stderr
    new = m.TaskRecord.model_validate_json(again.stdout)
    assert new.task_id != rec.task_id and new.pinned == "q03" and new.params == rec.params
    shown = fleet.cli("task", "show", new.task_id)
    assert f"a retry of {rec.task_id}" in shown.stdout, shown.stdout
    not_final = fleet.cli("task", "retry", new.task_id)
    assert not_final.returncode == 2 and "only a failed or canceled task" in not_final.stderr
    canceled = fleet.cli("task", "cancel", "--qubot", "q03", "--json")
    assert canceled.returncode == 0, canceled.stderr
    ids = {m.TaskRecord.model_validate_json(x).task_id for x in canceled.stdout.splitlines()}
    assert new.task_id in ids and fleet.get(new.task_id).state == "canceled"
    listed = fleet.cli("task", "list", "--fields", "task,state,request")
    assert listed.returncode == 0 and "REQUEST" in listed.stdout and "KIND" not in listed.stdout, listed.stdout
    assert f"{rec.task_id}-retry-" in listed.stdout
    wide = fleet.cli("task", "list", "--wide")
    assert "PINNED" in wide.stdout and "CREATED" in wide.stdout, wide.stdout


def test_watch_shows_progress_from_the_qubots_events(fleet: Fleet) -> None:
    """`task watch --events` shows episodes done of all from a learn task's progress events."""
    watch = fleet.procs.start("task", "watch", "--events", "--duration", "40", *fleet.router.mesh_args, name="watch")
    rec = fleet.submit("learn", {"episodes": 1000}, qubot="q02")  # progress every 100 episodes
    try:
        line = watch.wait_for(f"progress {rec.task_id}", timeout=30)
        assert " of 1000" in line and "episode " in line, line
    finally:
        fleet.cli("task", "cancel", rec.task_id)


def test_10_status_shows_qnet_and_the_recording_file(fleet: Fleet) -> None:
    """`status` did not mention qnet, nor where the mainframe records."""
    out = fleet.cli("status")
    assert out.returncode == 0, out.stderr
    assert "qnet:      alive" in out.stdout and "eavesdropper on q01 -> q02" in out.stdout, out.stdout
    assert f"recording: {fleet.record}" in out.stdout, out.stdout
