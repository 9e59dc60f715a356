"""A load generator: one process, one zenoh session, standing in for many qubots.

Why: a mainframe's own limit cannot be found with real qubot processes on a 2-core
machine (256 interpreters already starve it, docs/scaling.md), so this process plays N
qubots on the wire exactly as the contract says a qubot behaves, at a fraction of the
cost: per stand-in its own liveliness token, its `bid`, `bids` and `assign`
queryables, its QubotState at `--rate` Hz and the TaskEvents a task needs (`accepted`,
`started`, then `completed` after a seeded time, the final one put again every second
until the mainframe's record shows it has it, as nodes/qubot_outbox.py does).

What a stand-in is not: a robot. It has no MQCU and plans nothing; its bid is the
Manhattan distance from its cell to the goal and it "drives" by waiting. It runs with
the traffic rules off (its states carry no `traffic` view), which the mainframe allows
(`qubot --traffic off`; nodes/mainframe/traffic.py skips such states), because the
traffic schedule is measured on its own (`bench traffic`) and thousands of stand-ins on
one 32x32 floor would measure the floor, not the mainframe.

Bounded work per tick, no thread per stand-in: the main thread publishes every period
in `SLOTS` slices (each stand-in in its own slice, so the fleet's states are spread
over the period as independent qubots' are), each state built from bytes encoded once
per status change; one worker thread answers every stand-in's queries from one queue
(zenoh's callbacks only enqueue). `StandIns` holds the rules with `now` passed in; the
process around it only moves messages.

Run: `python -m qubot_fleet.bench.loadgen --fleet F -e ENDPOINT --qubots 250 --first 1`.
Prints `loadgen ready`, then `loadgen-report {json}` every second and at the end (with
`sent`: states published per stand-in).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import ENCODING, DecodeError, decode, encode, to_bytes
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.rpc import Rejections
from qubot_fleet.nodes.qubot_state import StateEncoder
from qubot_fleet.tasks.params import NavigateParams
from qubot_fleet.world.grid import Cell

log = logging.getLogger("qubot_fleet.loadgen")

__all__ = ["StandIns", "main", "stand_in_ids"]

KINDS = ("navigate",)
SLOTS = 10  # slices of one period the states are spread over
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

    def _final(self, s: _Stand, key: tuple[str, int], kind: str, now_ns: int, now_s: float, **extra: Any) -> m.TaskEvent:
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
            payload = s.head + b"%d,\"stamp_ns\":%d" % (s.seq, stamp_ns) + tail
            s.seq += 1
            return payload

    def sent(self) -> dict[str, int]:
        with self._lock:
            return {q: s.seq for q, s in self.stands.items()}


# -- the process ---------------------------------------------------------------------------------
_MODELS: dict[str, type[Any]] = {"bid": m.TaskRecord, "bids": m.BidRequest, "assign": m.Assignment}


class _Shell:
    """The zenoh side: declarations, the query worker, the publishing loop."""

    def __init__(self, session: Any, keys: Keys, core: StandIns) -> None:
        self.session, self.keys, self.core = session, keys, core
        self.rejections = Rejections(log)
        self.queries: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.records: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self.answered = 0
        self.events_sent = 0
        self._decls: list[Any] = []
        self.pubs: dict[str, Any] = {}
        for q in core.stands:
            self._decls.append(session.liveliness().declare_token(keys.qubot_token(q)))
            for kind, key in (("bid", keys.qubot_bid(q)), ("bids", keys.qubot_bids(q)), ("assign", keys.qubot_assign(q))):
                self._decls.append(session.declare_queryable(key, self._enqueue(kind, q)))
            self.pubs[q] = session.declare_publisher(keys.qubot_state(q))
        self._decls.append(session.declare_subscriber(keys.all_tasks, lambda s: self.records.put(to_bytes(s.payload))))
        self._worker = threading.Thread(target=self._serve, name="loadgen queries", daemon=True)
        self._worker.start()

    def _enqueue(self, kind: str, qubot: str) -> Any:
        return lambda query: self.queries.put((kind, qubot, query))  # zenoh's thread: hand over only

    def _serve(self) -> None:
        while True:
            item = self.queries.get()
            if item is None:
                return
            kind, qubot, query = item
            try:
                self._answer(kind, qubot, query)
            except Exception as exc:  # a bug in one answer must not stop the stand-ins
                self.rejections.add("handler-failed", str(query.key_expr), f"{type(exc).__name__}: {exc}")
            finally:
                query.drop()

    def _answer(self, kind: str, qubot: str, query: Any) -> None:
        key = {"bid": self.keys.qubot_bid, "bids": self.keys.qubot_bids, "assign": self.keys.qubot_assign}[kind](qubot)
        try:
            body = decode(to_bytes(query.payload), _MODELS[kind])
        except DecodeError as exc:
            self.rejections.add(exc.reason, key, exc.detail)
            query.reply_err(encode(m.ErrorReply(error=exc.reason, detail=exc.detail)), encoding=ENCODING)
            return
        events: list[m.TaskEvent] = []
        if kind == "bid":
            reply: Any = self.core.bid(qubot, body)
        elif kind == "bids":
            reply = self.core.bids(qubot, body)
        else:
            reply, events = self.core.assign(qubot, body, time.monotonic(), m.now_ns())
        query.reply(key, encode(reply), encoding=ENCODING)
        self.answered += 1
        self.put_events(events)

    def put_events(self, events: list[m.TaskEvent]) -> None:
        for ev in events:
            self.session.put(self.keys.qubot_event(ev.qubot), encode(ev), encoding=ENCODING)
            self.events_sent += 1

    def take_records(self) -> None:
        while True:
            try:
                raw = self.records.get_nowait()
            except queue.Empty:
                return
            try:
                self.core.acknowledged(decode(raw, m.TaskRecord))
            except DecodeError:
                continue

    def await_listeners(self, stop: Any, timeout: float) -> None:
        """Hold the first states until the mainframe's subscription is known (bounded), so seq 0 is recorded."""
        deadline = time.monotonic() + timeout
        for pub in self.pubs.values():
            while not pub.matching_status.matching and time.monotonic() < deadline and not stop.is_set():
                stop.wait(0.01)

    def run(self, stop: Any, rate: float, report: Any) -> None:
        ids = list(self.core.stands)
        slices = [ids[i::SLOTS] for i in range(SLOTS)]
        step = 1.0 / (rate * SLOTS)
        next_t, next_report, k = time.monotonic(), time.monotonic() + 1.0, 0
        while not stop.is_set():
            now_ns = m.now_ns()
            for q in slices[k % SLOTS]:
                self.pubs[q].put(self.core.state(q, now_ns), encoding=ENCODING)
            self.take_records()
            self.put_events(self.core.tick(time.monotonic(), now_ns))
            k += 1
            next_t = max(next_t + step, time.monotonic() - step)
            if time.monotonic() >= next_report:
                next_report += 1.0
                report(False)
            stop.wait(max(0.0, next_t - time.monotonic()))
        now_ns = m.now_ns()
        for q in ids:  # the last state says offline, as a qubot's does
            self.pubs[q].put(self.core.state(q, now_ns, "offline"), encoding=ENCODING)

    def close(self) -> None:
        self.queries.put(None)
        self._worker.join(timeout=2)
        for pub in self.pubs.values():
            pub.undeclare()
        for d in self._decls:
            try:
                d.undeclare()
            except Exception:  # gone with its session
                pass


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="qubot_fleet.bench.loadgen", description=__doc__.split("\n")[0])
    p.add_argument("--fleet", required=True)
    p.add_argument("-e", "--connect", action="append", default=[])
    p.add_argument("--qubots", type=int, default=250, help="stand-ins in this process")
    p.add_argument("--first", type=int, default=1, help="number of the first stand-in's id (q0001 = 1)")
    p.add_argument("--total", type=int, default=None, help="stand-ins over all generators (spreads the cells)")
    p.add_argument("--map", default="rooms_with_corridor")
    p.add_argument("--rate", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--task-s", type=float, nargs=2, default=(0.5, 2.0), metavar=("MIN", "MAX"))
    args = p.parse_args(argv)
    if args.qubots < 1 or args.first < 1 or args.rate <= 0 or not 0 <= args.task_s[0] <= args.task_s[1]:
        p.error("--qubots, --first and --rate must be positive, --task-s MIN <= MAX")

    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
    from qubot_fleet.ops.fleet_plan import spread_starts
    from qubot_fleet.world.grid import load_world

    init_zenoh_logging()
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    stop = StopFlag()
    world = load_world(args.map)
    total = max(args.total or 0, args.first - 1 + args.qubots)
    cells = spread_starts(world, total)[args.first - 1 : args.first - 1 + args.qubots]
    ids = stand_in_ids(args.first, args.qubots, max(4, len(str(total))))
    core = StandIns(ids, list(cells), world.name, args.seed + args.first, tuple(args.task_s), m.now_ns())
    with open_session(MeshOptions(mode="client", connect=args.connect)) as session:
        shell = _Shell(session, Keys(args.fleet), core)

        def report(final: bool) -> None:
            t = os.times()
            data: dict[str, Any] = {
                "states": sum(core.sent().values()),
                "answered": shell.answered,
                "events": shell.events_sent,
                "rejected": shell.rejections.snapshot(),
                "counts": dict(core.counts),
                "cpu": t.user + t.system,
                "final": final,
            }
            if final:
                data["sent"] = core.sent()
            print("loadgen-report " + json.dumps(data), flush=True)

        shell.await_listeners(stop, 5.0)
        print("loadgen ready", flush=True)
        try:
            shell.run(stop, args.rate, report)
        finally:
            shell.close()
        report(True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
