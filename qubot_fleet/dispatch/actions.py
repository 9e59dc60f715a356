"""What the dispatcher asks the world to do; the node carries these out.

The dispatcher never touches the network, the clock or the disk: it answers each event
with a list of these actions, so every rule can be tested by feeding events and reading
actions, and the zenoh code around it stays a thin loop.
"""

from __future__ import annotations

from dataclasses import dataclass

from qubot_fleet.contract.messages import Assignment, TaskRecord


@dataclass(frozen=True)
class PublishRecord:
    """A record changed: commit it to the ledger, then put it on `task/<id>`."""

    record: TaskRecord


@dataclass(frozen=True)
class QueryBids:
    """Run one round of the batch auction: query `qubot/<id>/bids` of each qubot in `asks`
    at once, with a BidRequest of the tasks named for it (records in `tasks`), take what
    arrives within `window_s` seconds, then feed every Bid back, flat, with
    `Dispatcher.bids_collected(auction, ...)`.

    Concrete keys, not `qubot/*/bids`: the contract's query servers refuse wildcard
    queries, each qubot is asked for its own share (peers and pins differ), and the
    dispatcher knows who is alive anyway."""

    auction: int
    tasks: tuple[TaskRecord, ...]
    asks: tuple[tuple[str, tuple[str, ...]], ...]  # (qubot, the task ids it is asked for)
    window_s: float

    @property
    def qubots(self) -> tuple[str, ...]:
        """Everyone asked in this round, in id order."""
        return tuple(q for q, _ in self.asks)


@dataclass(frozen=True)
class SendAssignment:
    """Query `qubot/<qubot>/assign` once; feed the Ack (or the failure) back with
    `Dispatcher.assign_result`. The dispatcher schedules the retries itself."""

    qubot: str
    assignment: Assignment


@dataclass(frozen=True)
class Note:
    """A line worth logging (a transition, a stale event, a retry)."""

    level: str
    text: str


Action = PublishRecord | QueryBids | SendAssignment | Note
