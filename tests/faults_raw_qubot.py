"""A hostile or broken qubot as a raw zenoh process (issue 14's breaks 1 and 5).

It is NOT a qubot: it declares a qubot's token, bids the lowest cost on everything and
acknowledges every Assignment, and then, by `--mode`:

- `deep`: reports `started`, then a `completed` event on its own (holder's) event key
  whose `result` nests `--depth` levels deep, written as raw JSON bytes (the contract's
  models would refuse to build it);
- `blackhole`: never says anything again (a hung executor, or a hostile one);
- `mute`: never answers a bid request (a bidder that lets every auction run its full
  window);
- `instant`: reports `started` and `completed` (a small result) at once: a qubot with
  no work to do, so a test can push thousands of tasks through the mainframe;
- `slow`: answers every bid request after `--delay` seconds (a bidder on a loaded host
  that keeps a round open; each request is printed, `bids <auction> <tasks>`), and
  runs nothing it is assigned (it stays the holder until it is withdrawn);
- `huge`: bids `--cost` (raw JSON bytes, e.g. 1.7e308 or Infinity, which the contract's
  models would refuse to build) on everything (each request printed, as `slow`), then
  behaves as `blackhole`.

Every Assignment it gets is printed (`assigned <task> <attempt> <op>`), so a test can
see what it was handed and what it was asked to withdraw.

    python tests/faults_raw_qubot.py --id q09 --mode blackhole -e tcp/127.0.0.1:PORT
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import ENCODING
from qubot_fleet.contract.keys import Keys
from qubot_fleet.mesh.rpc import QueryServer, Rejections, Request
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.nodes.lifecycle import StopFlag


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--id", required=True)
    ap.add_argument("--fleet", default="default")
    ap.add_argument("--mode", choices=("deep", "blackhole", "instant", "mute", "slow", "huge"), required=True)
    ap.add_argument("--depth", type=int, default=300)
    ap.add_argument("--delay", type=float, default=0.5, help="slow: seconds before each bid answer")
    ap.add_argument("--cost", default="1.7e308", help="huge: the cost bid, as written in the JSON")
    ap.add_argument("-e", "--connect", action="append", default=[])
    args = ap.parse_args()
    keys = Keys(args.fleet)
    qid = args.id
    stop = StopFlag()
    seq = [0]

    def put_event(session: object, task_id: str, attempt: int, event: str, result: object = None) -> None:
        body = {
            "task_id": task_id,
            "qubot": qid,
            "attempt": attempt,
            "event": event,
            "seq": seq[0],
            "stamp_ns": time.time_ns(),
        }
        if result is not None:
            body["result"] = result
        seq[0] += 1
        session.put(keys.qubot_event(qid), json.dumps(body).encode(), encoding=ENCODING)  # type: ignore[attr-defined]

    with open_session(MeshOptions(mode="peer", connect=args.connect)) as session:

        def bid(req: Request[m.TaskRecord]) -> m.Bid:
            assert req.body is not None
            if args.mode == "mute":
                stop.wait()  # hold the query unanswered (until this process stops)
            return m.Bid(task_id=req.body.task_id, qubot=qid, cost=0.0)

        def bids(req: Request[m.BidRequest]) -> m.Bids:
            """A batch auction's round: cost 0 for every task (mute: no answer at all)."""
            assert req.body is not None
            if args.mode == "mute":
                stop.wait()
            if args.mode == "slow":
                print(f"bids {req.body.auction} {' '.join(t.task_id for t in req.body.tasks)}", flush=True)
                stop.wait(args.delay)
            tasks = req.body.tasks
            return m.Bids(
                auction=req.body.auction, qubot=qid, bids=[m.Bid(task_id=t.task_id, qubot=qid, cost=0.0) for t in tasks]
            )

        def assign(req: Request[m.Assignment]) -> m.Ack:
            a = req.body
            assert a is not None
            if args.mode != "instant":
                print(f"assigned {a.task.task_id} {a.attempt} {a.op}", flush=True)
            if args.mode == "instant" and a.op == "run":
                put_event(session, a.task.task_id, a.attempt, "started")
                put_event(session, a.task.task_id, a.attempt, "completed", {"moves": 0})
            if args.mode == "deep" and a.op == "run":
                deep: object = {"leaf": 1}
                for _ in range(args.depth):
                    deep = {"a": deep}
                put_event(session, a.task.task_id, a.attempt, "started")
                put_event(session, a.task.task_id, a.attempt, "completed", deep)
            return m.Ack(task_id=a.task.task_id, qubot=qid, attempt=a.attempt)

        def huge_bids(query: Any) -> None:
            """Zenoh's callback: a Bids reply written by hand, every cost `--cost`."""
            body = json.loads(query.payload.to_bytes())
            print(f"bids {body['auction']} {' '.join(t['task_id'] for t in body['tasks'])}", flush=True)
            bids = [
                f'{{"task_id": "{t["task_id"]}", "qubot": "{qid}", "cost": {args.cost}, "stamp_ns": {time.time_ns()}}}'
                for t in body["tasks"]
            ]
            raw = f'{{"auction": {body["auction"]}, "qubot": "{qid}", "bids": [{", ".join(bids)}], "stamp_ns": 1}}'
            query.reply(keys.qubot_bids(qid), raw.encode(), encoding=ENCODING)

        rejections = Rejections()
        servers: list[Any] = [
            QueryServer(session, keys.qubot_bid(qid), bid, m.TaskRecord, rejections),
            QueryServer(session, keys.qubot_assign(qid), assign, m.Assignment, rejections),
        ]
        if args.mode == "huge":
            raw_server = session.declare_queryable(keys.qubot_bids(qid), huge_bids)
        else:
            servers.append(QueryServer(session, keys.qubot_bids(qid), bids, m.BidRequest, rejections))
        token = session.liveliness().declare_token(keys.qubot_token(qid))
        print(f"raw qubot {qid} ready", flush=True)
        stop.wait()
        token.undeclare()
        for server in servers:
            server.close()
        if args.mode == "huge":
            raw_server.undeclare()


if __name__ == "__main__":
    main()
