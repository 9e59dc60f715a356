"""A partition between two hosts made of network namespaces (real processes, real links).

Host A (namespace qfa*) runs a router, the mainframe and q01; host B (qfb*) runs a router
and q02; the routers are joined over a veth pair with addresses of 10.231.x.0/30 that
exist only inside these two namespaces. Every process is a client of its own host's
router, as in deploy/'s multi-host layout.

The story: q01 is busy with a short task, so q02 wins a long one and starts it slowly.
The link is cut (`ip link set down`); after the lease the mainframe loses q02's token,
requeues the task and gives it to q01 (attempt 2). The link comes back before q02 is
done; q02 rejoins by itself and reports its completion of attempt 1 late. The rule
(dispatcher.py): a late completion of an awarded attempt is accepted while the task is
not final, so the ledger holds one completed record whose history shows both attempts,
and q01's attempt is withdrawn (op=cancel). The test measures the lease as seen by the
mainframe: link cut to requeue.

Skipped, with the reason, where namespaces cannot be made (not root, no `ip`).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, Processes
from faults_harness import start_mainframe, start_qubot

from qubot_fleet.contract import messages as m
from qubot_fleet.ops.process import ProcessSpec

pytestmark = [pytest.mark.slow, pytest.mark.long]
PORT = 7447  # a fresh namespace has no other listener


def ip(*args: str, ns: str | None = None) -> None:
    cmd = (["ip", "netns", "exec", ns, "ip"] if ns else ["ip"]) + list(args)
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=10)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {res.stderr.strip() or res.returncode}")


class Hosts:
    def __init__(self) -> None:
        tag = secrets.token_hex(3)
        self.a, self.b = f"qfa{tag}", f"qfb{tag}"
        self.veth_a, self.veth_b = f"qva{tag}", f"qvb{tag}"
        net = secrets.randbelow(256)
        self.addr_a, self.addr_b = f"10.231.{net}.1", f"10.231.{net}.2"

    def make(self) -> None:
        ip("netns", "add", self.a)
        ip("netns", "add", self.b)
        ip("link", "add", self.veth_a, "netns", self.a, "type", "veth", "peer", "name", self.veth_b, "netns", self.b)
        for ns, dev, addr in ((self.a, self.veth_a, self.addr_a), (self.b, self.veth_b, self.addr_b)):
            ip("link", "set", "lo", "up", ns=ns)
            ip("addr", "add", f"{addr}/30", "dev", dev, ns=ns)
            ip("link", "set", dev, "up", ns=ns)

    def cut(self) -> None:
        ip("link", "set", self.veth_a, "down", ns=self.a)

    def restore(self) -> None:
        ip("link", "set", self.veth_a, "up", ns=self.a)

    def remove(self) -> None:
        for ns in (self.a, self.b):  # deleting a namespace deletes its end of the veth pair
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)

    def run_in(self, ns: str) -> list[str]:
        return ["ip", "netns", "exec", ns]


@pytest.fixture
def hosts(procs: Processes) -> Iterator[Hosts]:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's `ip`")
    h = Hosts()
    try:
        h.make()
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        h.remove()
        pytest.skip(f"cannot make network namespaces here: {exc}")
    try:
        yield h
    finally:
        procs.close()  # first the processes inside, then their namespaces
        h.remove()


class Agent:
    """tests/faults_ns_agent.py inside a namespace: what it heard, and a command channel."""

    def __init__(self, procs: Processes, prefix: list[str], endpoint: str) -> None:
        argv = [sys.executable, str(ROOT / "tests" / "faults_ns_agent.py"), endpoint]
        spec = ProcessSpec(
            "agent", argv, module=None, prefix=prefix, env={"PYTHONPATH": str(ROOT)}, cwd=ROOT, stdin=True
        )
        self.child = procs.supervisor.spawn(spec)

    @property
    def heard(self) -> list[tuple[str, float, str]]:
        out = []
        for line in self.child.lines():
            if line.startswith("heard "):
                _, kind, t, body = line.split(" ", 3)
                out.append((kind, float(t), body))
        return out

    @property
    def replies(self) -> list[str]:
        return [line for line in self.child.lines() if line.startswith(("reply ", "error "))]

    def wait(self, pred: Any, timeout: float, what: str) -> Any:
        return self.child.wait_until(pred, timeout, what)

    def call(self, **cmd: Any) -> m.TaskRecord:
        n = len(self.replies)
        self.child.send(json.dumps(cmd))
        line = self.wait(lambda: self.replies[n] if len(self.replies) > n else None, 15, f"answering {cmd}")
        assert line.startswith("reply "), line
        return m.TaskRecord.model_validate_json(line[6:])

    def records(self, task_id: str) -> list[tuple[float, m.TaskRecord]]:
        return [
            (t, m.TaskRecord.model_validate_json(b))
            for k, t, b in self.heard
            if k == "record" and f'"task_id":"{task_id}"' in b.replace(" ", "")
        ]

    def record_when(self, task_id: str, pred: Any, timeout: float, what: str) -> tuple[float, m.TaskRecord]:
        def find() -> Any:
            return next(((t, r) for t, r in self.records(task_id) if pred(r)), None)

        return self.wait(find, timeout, f"{task_id} {what}")

    def mainframe_sees(self, qubots: set[str], since: float, timeout: float) -> float:
        def find() -> Any:
            for k, t, b in reversed(self.heard):
                if k == "mainframe" and t >= since:
                    return t if set(m.MainframeState.model_validate_json(b).qubots) == qubots else None
            return None

        return self.wait(find, timeout, f"mainframe seeing {sorted(qubots)}")

    def states(self, qubot: str) -> list[m.QubotState]:
        heard = [m.QubotState.model_validate_json(b) for k, _, b in self.heard if k == "state"]
        return [s for s in heard if s.id == qubot]

    def events(self) -> list[m.TaskEvent]:
        return [m.TaskEvent.model_validate_json(b) for k, _, b in self.heard if k == "event"]


def test_partition_requeues_after_the_lease_and_a_late_completion_is_kept_once(
    procs: Processes, hosts: Hosts, tmp_path: Path
) -> None:
    in_a, in_b = hosts.run_in(hosts.a), hosts.run_in(hosts.b)
    local = f"tcp/127.0.0.1:{PORT}"
    ra = procs.start("router", "-l", f"tcp/{hosts.addr_a}:{PORT}", "-l", local, name="router-a", prefix=in_a)
    rb = procs.start("router", "-l", local, "-e", f"tcp/{hosts.addr_a}:{PORT}", name="router-b", prefix=in_b)
    ra.wait_for("router ready", 30)
    rb.wait_for("router ready", 30)
    client = ["-m", "client", "-e", local]
    db = tmp_path / "fleet.db"
    mf = start_mainframe(procs, db, client, prefix=in_a)
    # Traffic off: this checks the dispatcher's lease and late-completion rules, and a qubot
    # on the traffic schedule does not move while it is cut off from it (so it could not
    # complete late); test_traffic_fleet holds the traffic rules through faults.
    alone = ["--traffic", "off"]
    q1 = start_qubot(procs, "q01", "0,12", client, rate=1, seed=1, prefix=in_a, extra=alone)
    q2 = start_qubot(procs, "q02", "12,12", client, rate=0.5, seed=2, prefix=in_b, extra=alone)
    agent = Agent(procs, in_a, local)
    for child, text in ((mf, "mainframe ready"), (q1, "qubot q01 ready"), (q2, "qubot q02 ready")):
        child.wait_for(text, 60)
    agent.mainframe_sees({"q01", "q02"}, 0, 40)

    short = agent.call(op="submit", goal=[0, 10], qubot="q01", rid="p-short")  # keeps q01 busy
    agent.record_when(short.task_id, lambda r: r.state == "underway", 20, "underway")
    long = agent.call(op="submit", goal=[12, 0], rid="p-long")  # 12 moves at 0.5 Hz for q02: ~24 s
    _t_started, rec = agent.record_when(long.task_id, lambda r: r.state == "underway", 20, "underway")
    assert rec.qubot == "q02" and rec.attempts == 1
    # cut the link once q02 is on its way (it left its start cell)
    agent.wait(lambda: any(tuple(s.cell) != (12, 12) for s in agent.states("q02")), 20, "q02 on its way")

    t_cut = time.monotonic()
    hosts.cut()
    t_requeued, rec = agent.record_when(
        long.task_id, lambda r: r.state == "queued" and r.attempts == 1 and len(r.history) > 1, 40, "requeued"
    )
    assert "q02 lost" in rec.history[-1].note
    lease = t_requeued - t_cut
    t_reassigned, rec = agent.record_when(
        long.task_id, lambda r: r.state in ("assigned", "underway") and r.attempts == 2, 20, "reassigned"
    )
    assert rec.qubot == "q01"

    t_restore = time.monotonic()
    hosts.restore()
    t_rejoined = agent.mainframe_sees({"q01", "q02"}, t_restore, 40)
    t_done, final = agent.record_when(long.task_id, lambda r: r.state in m.FINAL_STATES, 60, "final")
    print(
        f"\npartition: link cut -> requeued {lease:.1f} s (the lease); -> reassigned to q01 "
        f"{t_reassigned - t_cut:.1f} s; link restored -> q02 listed again {t_rejoined - t_restore:.1f} s; "
        f"late completion {t_done - t_restore:.1f} s after the restore"
    )
    # zenoh's default lease is 10 s (keep-alives every 2.5 s): the loss is seen after
    # about that, never before it; the upper bound leaves room for a loaded machine.
    assert 5.0 < lease < 25.0

    assert final.state == "completed" and final.qubot == "q02" and final.attempts == 2, final.history
    assert [(s.state, s.qubot) for s in final.history] == [
        ("queued", None),
        ("assigned", "q02"),
        ("underway", "q02"),
        ("queued", None),
        ("assigned", "q01"),
        ("underway", "q01"),
        ("completed", "q02"),
    ], final.history
    assert "late completion of attempt 1 by q02" in final.history[-1].note
    assert tuple(final.result["cell"]) == (12, 0)
    # q01's attempt was withdrawn, and it said so
    agent.wait(
        lambda: any(e.task_id == long.task_id and e.qubot == "q01" and e.event == "canceled" for e in agent.events()),
        20,
        "q01 canceling attempt 2",
    )
    assert agent.call(op="get", task=long.task_id).state == "completed"
    # one record in the ledger, completed, with both attempts in its history
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        rows = conn.execute("SELECT state, attempts, record FROM tasks WHERE request_id = 'p-long'").fetchall()
    assert len(rows) == 1 and rows[0][:2] == ("completed", 2)
    stored = m.TaskRecord.model_validate_json(rows[0][2])
    assert {s.attempt for s in stored.history if s.state == "assigned"} == {1, 2}
    for p in (mf, q1, q2, ra, rb):
        assert p.proc.poll() is None, f"{p.name} died:\n{p.output()}"
