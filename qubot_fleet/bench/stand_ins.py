"""The stand-in qubots of the load generator (`bench/loadgen.py`): their rules, no network.

Why apart from the process: every message a stand-in sends must be one the contract
accepts, and that is tested here without zenoh. A stand-in is not a robot: no MQCU, no
planning; its bid is the Manhattan distance from its cell to the goal, and it "drives"
by waiting a seeded time. Its TaskEvents are a real qubot's (`accepted` at once,
`started` 0.1 s later, `completed` after the drive), the final one put again every
`RESEND_S` until the mainframe's record shows it has it (as nodes/qubot_outbox.py does).
Each state is the contract's own encoding (nodes/qubot_state.StateEncoder) of the
stand-in's status, made once per change; per state only `seq` and `stamp_ns` are
formatted in. Thread-safe: queries arrive on one thread, ticks on another; `now` is
always passed in.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qubot_fleet.contract import messages as m
from qubot_fleet.nodes.qubot_state import StateEncoder
from qubot_fleet.tasks.params import NavigateParams
from qubot_fleet.world.grid import Cell

__all__ = ["KINDS", "RESEND_S", "StandIns", "stand_in_ids"]

KINDS = ("navigate",)
RESEND_S = 1.0  # a final event is put again this often until its record is final


def stand_in_ids(first: int, n: int, width: int = 4) -> list[str]:
    """Ids `q0001`... numbered from `first`: generators given disjoint ranges never share one."""
    return [f"q{i:0{width}d}" for i in range(first, first + n)]


@dataclass
class _Job:
    task_id: str
    attempt: int
    goal: Cell
    start_s: float  # when `started` is due
    done_s: float  # when `completed` is due
    started: bool = False


@dataclass
class _Stand:
    qubot: str
    cell: Cell
    encoder: StateEncoder
    boot_ns: int
    moved_ns: int
    head: bytes = b""
    tail: bytes = b""
    seq: int = 0
    event_seq: int = 0
    job: _Job | None = None
    finished: dict[tuple[str, int], m.TaskEvent] = field(default_factory=dict)

    def encode_tail(self) -> None:
        """The state's bytes after `stamp_ns`, from the contract's own encoder, once per change."""
        job = self.job
        raw = self.encoder.encode(
            0,
            0,
            self.cell,
            "busy" if job else "idle",
            job.task_id if job else None,
            job.goal if job else None,
            moved_ns=self.moved_ns,
            boot_ns=self.boot_ns,
        )
        cut = raw.index(b'"seq":') + len(b'"seq":')
        self.head, self.tail = raw[:cut], raw[raw.index(b',"cell":') :]


class StandIns:
    """The stand-ins' rules, with `now` passed in; thread-safe (queries on one thread,
    ticks on another). Every output is a contract message or its exact bytes."""

    def __init__(
        self, ids: list[str], cells: list[Cell], world: str, seed: int, task_s: tuple[float, float], now_ns: int
    ) -> None:
        self._lock = threading.Lock()
        self._rng = np.random.default_rng(seed)
        self.task_s = task_s
        self.stands = {
            q: _Stand(q, c, StateEncoder(q, world, KINDS), now_ns, now_ns) for q, c in zip(ids, cells, strict=True)
        }
        for s in self.stands.values():
            s.encode_tail()
        self._held: dict[tuple[str, int], tuple[str, m.TaskEvent, float]] = {}  # finals until acknowledged
        self.counts: dict[str, int] = {"bids": 0, "accepted": 0, "refused": 0, "completed": 0, "canceled": 0}

    # -- queries ---------------------------------------------------------------------------
    def _bid(self, s: _Stand, record: m.TaskRecord) -> m.Bid:
        params = record.params
        why = None
        if record.pinned is not None and record.pinned != s.qubot:
            why = f"pinned to {record.pinned}"
        elif not isinstance(params, NavigateParams):
            why = f"unknown kind {params.kind!r} (this stand-in does navigate)"
        elif s.job is not None:
            why = "busy"
        if why is not None or not isinstance(params, NavigateParams):
            return m.Bid(task_id=record.task_id, qubot=s.qubot, declined=True, reason=why)
        goal = params.goal
        cost = abs(int(goal[0]) - s.cell[0]) + abs(int(goal[1]) - s.cell[1])
        return m.Bid(task_id=record.task_id, qubot=s.qubot, cost=float(cost))

    def bid(self, qubot: str, record: m.TaskRecord) -> m.Bid:
        with self._lock:
            self.counts["bids"] += 1
            return self._bid(self.stands[qubot], record)

    def bids(self, qubot: str, batch: m.BidRequest) -> m.Bids:
        with self._lock:
            s = self.stands[qubot]
            self.counts["bids"] += len(batch.tasks)
            return m.Bids(auction=batch.auction, qubot=qubot, bids=[self._bid(s, r) for r in batch.tasks])

    def assign(self, qubot: str, a: m.Assignment, now_s: float, now_ns: int) -> tuple[m.Ack, list[m.TaskEvent]]:
        """The Ack, and the events it causes (put by the caller after the reply)."""
        with self._lock:
            s = self.stands[qubot]
            task, key = a.task, (a.task.task_id, a.attempt)
            job = s.job
            events: list[m.TaskEvent] = []
            accepted, duplicate, reason = True, False, None
            if a.op == "cancel":
                if job is not None and (job.task_id, job.attempt) == key:
                    s.job = None
                    s.encode_tail()
                    events.append(self._final(s, key, "canceled", now_ns, now_s))
                    self.counts["canceled"] += 1
                elif key in s.finished:
                    duplicate = True
                else:
                    accepted, reason = False, f"{task.task_id} attempt {a.attempt} is not running on {qubot}"
            elif key in s.finished or (job is not None and (job.task_id, job.attempt) == key):
                duplicate = True
            elif job is not None:
                accepted, reason = False, "busy"
            elif not isinstance(task.params, NavigateParams) or (task.pinned not in (None, qubot)):
                accepted, reason = False, f"cannot run {task.params.kind} here"
            else:
                goal = (int(task.params.goal[0]), int(task.params.goal[1]))
                run_s = float(self._rng.uniform(*self.task_s))
                s.job = _Job(task.task_id, a.attempt, goal, now_s + 0.1, now_s + 0.1 + run_s)
                s.encode_tail()
                events.append(self._event(s, key, "accepted", now_ns, detail={"kind": "navigate"}))
            self.counts["accepted" if accepted else "refused"] += 1
            ack = m.Ack(
                task_id=task.task_id,
                qubot=qubot,
                attempt=a.attempt,
                accepted=accepted,
                duplicate=duplicate,
                reason=reason,
            )
            return ack, events

    # -- the tick ----------------------------------------------------------------------------
    def _event(self, s: _Stand, key: tuple[str, int], kind: Any, now_ns: int, **extra: Any) -> m.TaskEvent:
        ev = m.TaskEvent(
            task_id=key[0], qubot=s.qubot, attempt=key[1], event=kind, seq=s.event_seq, stamp_ns=now_ns, **extra
        )
        s.event_seq += 1
        return ev

    def _final(
        self, s: _Stand, key: tuple[str, int], kind: str, now_ns: int, now_s: float, **extra: Any
    ) -> m.TaskEvent:
        ev = self._event(s, key, kind, now_ns, cell=s.cell, **extra)
        s.finished[key] = ev
        self._held[key] = (s.qubot, ev, now_s + RESEND_S)
        return ev

    def tick(self, now_s: float, now_ns: int) -> list[m.TaskEvent]:
        """Events due now: jobs started and completed, finals put again."""
        out: list[m.TaskEvent] = []
        with self._lock:
            for s in self.stands.values():
                job = s.job
                if job is None:
                    continue
                key = (job.task_id, job.attempt)
                if not job.started and now_s >= job.start_s:
                    job.started = True
                    out.append(self._event(s, key, "started", now_ns, cell=s.cell, detail={"kind": "navigate"}))
                elif job.started and now_s >= job.done_s:
                    moves = abs(job.goal[0] - s.cell[0]) + abs(job.goal[1] - s.cell[1])
                    s.cell, s.moved_ns, s.job = job.goal, now_ns, None
                    s.encode_tail()
                    out.append(
                        self._final(s, key, "completed", now_ns, now_s, result={"cell": list(job.goal), "moves": moves})
                    )
                    self.counts["completed"] += 1
            for key, (qubot, ev, due) in list(self._held.items()):
                if now_s >= due:
                    self._held[key] = (qubot, ev, now_s + RESEND_S)
                    out.append(ev)
        return out

    def acknowledged(self, record: m.TaskRecord) -> None:
        """The mainframe's published record: a final one (or a later attempt) ends the resends."""
        with self._lock:
            for key in [k for k in self._held if k[0] == record.task_id]:
                if record.state in m.FINAL_STATES or record.attempts > key[1]:
                    del self._held[key]

    def state(self, qubot: str, stamp_ns: int, status: str | None = None) -> bytes:
        """The next QubotState of `qubot` as bytes (`status` offline for the last one)."""
        with self._lock:
            s = self.stands[qubot]
            tail = s.tail
            if status is not None:
                tail = tail.replace(b'"status":"idle"', b'"status":"offline"').replace(
                    b'"status":"busy"', b'"status":"offline"'
                )
            payload = s.head + b'%d,"stamp_ns":%d' % (s.seq, stamp_ns) + tail
            s.seq += 1
            return payload

    def sent(self) -> dict[str, int]:
        with self._lock:
            return {q: s.seq for q, s in self.stands.items()}
