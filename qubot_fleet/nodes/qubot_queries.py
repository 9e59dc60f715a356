"""A qubot's answers to the mainframe: a bid, a batch round's bids, an assignment.

Why apart from the node (`qubot_node.py`): these run on QueryServer worker threads, and
touch nothing but the runtime, whose bid/assign/cancel are safe from any thread; bad
input is a RequestError the server replies with, never an exception on the tick thread.
"""

from __future__ import annotations

import logging

from qubot_fleet.contract import messages as m
from qubot_fleet.mesh.rpc import Request, RequestError
from qubot_fleet.robot.runtime import QubotRuntime

log = logging.getLogger("qubot_fleet.qubot")


class QubotQueries:
    """The bid, bids and assign handlers of one qubot."""

    def __init__(self, qubot_id: str, runtime: QubotRuntime) -> None:
        self.qubot_id = qubot_id
        self.runtime = runtime

    def bid(self, req: Request[m.TaskRecord]) -> m.Bid:
        record = req.body
        if record is None:
            raise RequestError("empty", "the bid query carries no TaskRecord")
        answer = self.runtime.bid(record.task_id, record.params, record.pinned)
        return m.Bid(
            task_id=record.task_id,
            qubot=self.qubot_id,
            cost=answer.cost,
            declined=answer.declined,
            reason=answer.reason,
        )

    def bids(self, req: Request[m.BidRequest]) -> m.Bids:
        """A batch auction's round: a Bid (cost or decline) for every task asked, in order."""
        batch = req.body
        if batch is None:
            raise RequestError("empty", "the bids query carries no BidRequest")
        me = self.qubot_id
        bids = []
        for record in batch.tasks:
            answer = self.runtime.bid(record.task_id, record.params, record.pinned)
            bids.append(
                m.Bid(
                    task_id=record.task_id, qubot=me, cost=answer.cost, declined=answer.declined, reason=answer.reason
                )
            )
        return m.Bids(auction=batch.auction, qubot=me, bids=bids)

    def assign(self, req: Request[m.Assignment]) -> m.Ack:
        a = req.body
        if a is None:
            raise RequestError("empty", "the assign query carries no Assignment")
        task = a.task
        if a.op == "cancel":
            ack = self.runtime.cancel(task.task_id, a.attempt)
        else:  # the params were decoded with the Assignment: a typed object of the task's kind
            ack = self.runtime.assign(task.task_id, task.params, a.attempt, task.pinned)
        log.info(
            "assign %s %s attempt %d: %s%s",
            a.op,
            task.task_id,
            a.attempt,
            "accepted" if ack.accepted else f"refused ({ack.reason})",
            " (duplicate)" if ack.duplicate else "",
        )
        return m.Ack(
            task_id=task.task_id,
            qubot=self.qubot_id,
            attempt=a.attempt,
            accepted=ack.accepted,
            duplicate=ack.duplicate,
            reason=ack.reason,
        )
