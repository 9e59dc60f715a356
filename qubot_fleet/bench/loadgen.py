"""A load generator: one process, one zenoh session, standing in for many qubots.

Why: a mainframe's own limit cannot be found with real qubot processes on a 2-core
machine (256 interpreters already starve it, docs/scaling.md), so this process plays N
qubots on the wire as the contract says a qubot behaves (their rules:
`bench/stand_ins.py`), at a fraction of the cost: per stand-in its own liveliness
token, its `bid`, `bids` and `assign` queryables, its QubotState at `--rate` Hz and the
TaskEvents a task needs.

The stand-ins run with the traffic rules off (their states carry no `traffic` view),
which the mainframe allows (`qubot --traffic off`; nodes/mainframe/traffic.py skips
such states), because the traffic schedule is measured on its own (`bench traffic`)
and thousands of stand-ins on one 32x32 floor would measure the floor, not the
mainframe.

Bounded work per tick, no thread per stand-in: the main thread publishes every period
in `SLOTS` slices (each stand-in in its own slice, so the fleet's states are spread
over the period as independent qubots' are); one worker thread answers every
stand-in's queries from one queue (zenoh's callbacks only enqueue), a bad one with an
error reply, counted.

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
from typing import Any

from qubot_fleet.bench.stand_ins import StandIns, stand_in_ids
from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import ENCODING, DecodeError, decode, encode, to_bytes
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.rpc import Rejections

log = logging.getLogger("qubot_fleet.loadgen")

__all__ = ["main"]

SLOTS = 10  # slices of one period the states are spread over

_MODELS: dict[str, type[Any]] = {"bid": m.TaskRecord, "bids": m.BidRequest, "assign": m.Assignment}


class _Shell:
    """The zenoh side: declarations, the query worker, the publishing loop."""

    def __init__(self, session: Any, keys: Keys, core: StandIns) -> None:
        self.session, self.keys, self.core = session, keys, core
        self.rejections = Rejections(log)
        self.queries: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self.records: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self.answered = 0
        self._last: tuple[str, bytes, Any] = ("", b"", None)  # the latest query payload decoded (worker thread)
        self.events_sent = 0
        self._decls: list[Any] = []
        self.pubs: dict[str, Any] = {}
        for q in core.stands:
            self._decls.append(session.liveliness().declare_token(keys.qubot_token(q)))
            for kind, key in (
                ("bid", keys.qubot_bid(q)),
                ("bids", keys.qubot_bids(q)),
                ("assign", keys.qubot_assign(q)),
            ):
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
        raw = to_bytes(query.payload)
        try:
            if self._last[0] == kind and self._last[1] == raw:
                body = self._last[2]  # a round asks every stand-in the same bytes: validated once
            else:
                body = decode(raw, _MODELS[kind])
                self._last = (kind, raw, body)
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
        # Matching is known before every route is: with hundreds of new publishers at once
        # a seq 0 was lost about once in 20,000 states (a start-up race, not the mainframe's load).
        stop.wait(0.5)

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
        time.sleep(0.5)  # the last puts leave before the session closes (else the final ones are lost)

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
