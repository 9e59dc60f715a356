"""Real qnet + qubot processes for the comms tests, with the test playing the mainframe.

The test assigns tasks straight to a qubot's `assign` queryable and waits for the
final TaskEvent, exactly as the mainframe does (task protocol in the brief), so these
tests need no mainframe process.
"""

from __future__ import annotations

import queue
import time
from typing import Any

from qubot_fleet import messages as m
from qubot_fleet.mesh.codec import decode
from qubot_fleet.mesh.keys import Keys
from qubot_fleet.mesh.rpc import call

RATE = "50"  # ticks per second: protocol round trips take a tick or two


def start_comms_fleet(procs: Any, router: Any, fleet: str, qnet_args: list[str], ids: tuple[str, ...] = ("q01", "q02")) -> dict[str, Any]:
    """Start qnet and the qubots of one fleet (all at once), wait until all are ready."""
    children = {"qnet": procs.start("qnet", "--fleet", fleet, *qnet_args, *router.mesh_args, name=f"{fleet}-qnet")}
    for i, q in enumerate(ids):
        children[q] = procs.start("qubot", "--id", q, "--fleet", fleet, "--rate", RATE, "--seed", str(10 + i),
                                  *router.mesh_args, name=f"{fleet}-{q}")
    children["qnet"].wait_for("qnet ready", timeout=30)
    for q in ids:
        children[q].wait_for(f"qubot {q} ready", timeout=30)
    return children


class Assigner:
    """Hands tasks to qubots and collects their final events."""

    def __init__(self, session: Any, fleet: str) -> None:
        self.session = session
        self.keys = Keys(fleet)
        self.events: queue.Queue = queue.Queue()
        self.sub = session.declare_subscriber(self.keys.all_events, lambda s: self.events.put(bytes(s.payload.to_bytes())))
        self.n = 0
        time.sleep(0.3)

    def run(self, qubot: str, kind: str, params: dict[str, Any], timeout: float = 40.0) -> m.TaskEvent:
        self.n += 1
        task_id = f"{kind}-{self.n}"
        now = m.now_ns()
        rec = m.TaskRecord(task_id=task_id, request_id=task_id, kind=kind,  # type: ignore[arg-type]
                           params=m.validate_params(kind, params).model_dump(mode="json"),
                           state="assigned", qubot=qubot, attempts=1, created_ns=now, updated_ns=now)
        ack = call(self.session, self.keys.qubot_assign(qubot), m.Ack, m.Assignment(task=rec, attempt=1), timeout=5)
        assert ack.accepted, ack
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                ev = decode(self.events.get(timeout=0.5), m.TaskEvent)
            except queue.Empty:
                continue
            if ev.task_id == task_id and ev.event in ("completed", "failed", "canceled"):
                return ev
        raise AssertionError(f"{task_id} on {qubot} did not finish within {timeout} s")
