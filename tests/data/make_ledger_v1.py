"""Make `ledger_v1.db`, a schema-1 ledger written by the version-1 code (wire contract 1,
where a task's pin is kept in `history[0].qubot`), for test_ledger_sqlite's migration test.

It must run against the old package, e.g. from a checkout of commit ad22d9c:

    git archive ad22d9c qubot_fleet | tar -x -C /tmp/v1
    PYTHONPATH=/tmp/v1 python tests/data/make_ledger_v1.py tests/data/ledger_v1.db

Three tasks: t0001 pinned to q02 and still queued, t0002 unpinned and assigned to q01
(attempt 1), t0003 pinned to q01 and canceled.
"""

from __future__ import annotations

import sys
from pathlib import Path

from qubot_fleet.contract.messages import CONTRACT_VERSION, Bid, TaskRequest
from qubot_fleet.dispatch.actions import PublishRecord, QueryBids
from qubot_fleet.dispatch.dispatcher import Dispatcher
from qubot_fleet.nodes.mainframe.ledger import SCHEMA_VERSION, Ledger

T0 = 1_700_000_000_000_000_000


def main(out: Path) -> None:
    if CONTRACT_VERSION != 1 or SCHEMA_VERSION != 1:
        raise SystemExit("run this with the version-1 package on PYTHONPATH (see the docstring)")
    if out.exists():
        raise SystemExit(f"{out} exists; not overwritten")
    d = Dispatcher()
    with Ledger(out) as ledger:

        def keep(actions: list) -> list:
            ledger.save([a.record for a in actions if isinstance(a, PublishRecord)])
            return actions

        keep(d.qubot_appeared("q01", T0))
        a, _, _ = d.submit(TaskRequest(request_id="r1", kind="navigate", params={"goal": [2, 3]}, qubot="q02"), T0 + 1)
        keep([PublishRecord(a)])
        b, _, acts = d.submit(TaskRequest(request_id="r2", kind="learn", params={"episodes": 50}), T0 + 2)
        keep(acts)
        auction = next(x for x in acts if isinstance(x, QueryBids))
        keep(d.bids_collected(auction.auction, [Bid(task_id=b.task_id, qubot="q01", cost=3.0)], T0 + 3))
        c, _, acts = d.submit(
            TaskRequest(request_id="r3", kind="navigate", params={"goal": [1, 0]}, qubot="q01"), T0 + 4
        )
        keep(acts)
        _, acts = d.cancel(c.task_id, T0 + 5)
        keep(acts)
    print(f"wrote {out}: " + ", ".join(f"{r.task_id} {r.state}" for r in d.list()))


if __name__ == "__main__":
    main(Path(sys.argv[1]))
