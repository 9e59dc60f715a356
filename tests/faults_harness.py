"""Shared by the fault tests (tests/test_faults_*.py): a fleet of real processes and an
observer session that records every TaskEvent, QubotState, task record and
MainframeState it hears, with its arrival time, so a test can assert on what happened
on the wire (who completed what, gaps in `seq`, when a task was reassigned).

Samples are only appended to lists inside zenoh callbacks (never decoded or blocked on).
"""

from __future__ import annotations

import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from conftest import Processes, Supervised, wait_until

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh import rpc

KEYS = Keys("default")


@dataclass
class Heard:
    """Everything the observer heard, as (monotonic arrival time, raw payload) pairs."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    events: list[tuple[float, bytes]] = field(default_factory=list)
    states: list[tuple[float, bytes]] = field(default_factory=list)
    records: list[tuple[float, bytes]] = field(default_factory=list)
    mainframe: list[tuple[float, bytes]] = field(default_factory=list)

    def _add(self, bucket: list[tuple[float, bytes]], sample: Any) -> None:
        item = (time.monotonic(), sample.payload.to_bytes())
        with self.lock:
            bucket.append(item)

    def task_events(self) -> list[m.TaskEvent]:
        with self.lock:
            raw = list(self.events)
        return [ev for _, ev in _valid(raw, m.TaskEvent)]

    def qubot_states(self) -> list[tuple[float, m.QubotState]]:
        """Valid states only (the fuzzer also puts junk on state keys)."""
        with self.lock:
            raw = list(self.states)
        return _valid(raw, m.QubotState)

    def task_records(self) -> list[tuple[float, m.TaskRecord]]:
        with self.lock:
            raw = list(self.records)
        return [(t, m.TaskRecord.model_validate_json(b)) for t, b in raw]

    def mainframe_states(self, since: float = 0.0) -> list[m.MainframeState]:
        with self.lock:
            raw = [b for t, b in self.mainframe if t >= since]
        return [m.MainframeState.model_validate_json(b) for b in raw]


def _valid(raw: list[tuple[float, bytes]], model: type) -> list[tuple[float, Any]]:
    out = []
    for t, b in raw:
        try:
            out.append((t, model.model_validate_json(b)))
        except ValueError:
            pass
    return out


def observe(session: Any) -> tuple[Heard, list[Any]]:
    """Subscribe to events, states, task records and the mainframe's heartbeat."""
    heard = Heard()
    subs = [
        session.declare_subscriber(KEYS.all_events, lambda s: heard._add(heard.events, s)),
        session.declare_subscriber(KEYS.all_states, lambda s: heard._add(heard.states, s)),
        session.declare_subscriber(KEYS.all_tasks, lambda s: heard._add(heard.records, s)),
        session.declare_subscriber(KEYS.mainframe_state, lambda s: heard._add(heard.mainframe, s)),
    ]
    return heard, subs


def start_qubot(
    procs: Processes,
    qubot: str,
    start: str,
    mesh: list[str],
    rate: float = 10,
    seed: int = 0,
    prefix: list[str] | None = None,
    extra: list[str] | None = None,
) -> Supervised:
    """A real qubot process; `prefix` runs it under another command (`ip netns exec NS`)."""
    args = ["qubot", "--id", qubot, "--start", start, "--rate", f"{rate:g}", "--seed", str(seed), *(extra or []), *mesh]
    return procs.start(*args, name=qubot, prefix=prefix)


def start_mainframe(
    procs: Processes,
    db: Path,
    mesh: list[str],
    record: Path | None = None,
    extra: list[str] | None = None,
    prefix: list[str] | None = None,
    name: str = "mainframe",
) -> Supervised:
    args = ["mainframe", "--db", str(db), *(["--record", str(record)] if record else []), *(extra or []), *mesh]
    return procs.start(*args, name=name, prefix=prefix)


def submit_request(session: Any, req: m.TaskRequest, timeout: float = 5, tries: int = 3) -> m.TaskRecord:
    """Submit `req`, again on no reply, as the CLI does: a request id names one task, so a
    repeated submit gets the same task back (a reply lost on a loaded machine costs nothing)."""
    for attempt in range(tries):
        try:
            return rpc.call(session, KEYS.mainframe_submit, m.TaskRecord, req, timeout=timeout)
        except rpc.NoReply:
            if attempt == tries - 1:
                raise
    raise AssertionError("unreachable")


def submit(
    session: Any, goal: tuple[int, int], qubot: str | None = None, request_id: str | None = None, timeout: float = 5
) -> m.TaskRecord:
    req = m.TaskRequest(
        request_id=request_id or uuid.uuid4().hex, kind="navigate", params={"goal": list(goal)}, priority=5, qubot=qubot
    )
    return submit_request(session, req, timeout)


def get(session: Any, task_id: str, timeout: float = 5) -> m.TaskRecord:
    return rpc.call(session, KEYS.mainframe_task(task_id), m.TaskRecord, timeout=timeout)


def wait_task(
    session: Any, task_id: str, pred: Callable[[m.TaskRecord], bool], timeout: float = 30, what: str = ""
) -> m.TaskRecord:
    """Poll the mainframe until the record satisfies `pred` (an upper bound, not a timing)."""
    deadline = time.monotonic() + timeout
    last: m.TaskRecord | None = None
    while True:
        try:
            last = get(session, task_id, timeout=2)
            if pred(last):
                return last
        except (rpc.NoReply, rpc.RequestError):
            pass
        assert time.monotonic() < deadline, f"{task_id}: not {what} after {timeout} s: {last}"
        time.sleep(0.05)  # a poll of the record itself


def mainframe_sees(heard: Heard, qubots: set[str], timeout: float = 20, since: float = 0.0) -> None:
    """Wait for a MainframeState (heard after `since`) listing exactly `qubots` as alive."""

    def ok() -> bool:
        states = heard.mainframe_states(since)
        return bool(states) and set(states[-1].qubots) == qubots

    wait_until(ok, timeout, f"mainframe seeing {sorted(qubots)}")


def completions(events: list[m.TaskEvent]) -> dict[str, set[tuple[str, int]]]:
    """task id -> the distinct (qubot, attempt) executions that reported `completed`.
    A re-published final event (a duplicate Assignment after a mainframe restart) is the
    same execution, so it is counted once."""
    out: dict[str, set[tuple[str, int]]] = {}
    for ev in events:
        if ev.event == "completed":
            out.setdefault(ev.task_id, set()).add((ev.qubot, ev.attempt))
    return out


def seq_gaps(states: list[tuple[float, m.QubotState]], qubot: str) -> list[tuple[int, int]]:
    """(previous, next) pairs where a qubot's state `seq` jumped (one process run only)."""
    seqs = sorted({s.seq for _, s in states if s.id == qubot})
    return [(a, b) for a, b in zip(seqs, seqs[1:]) if b != a + 1]
