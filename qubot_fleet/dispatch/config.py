"""The dispatcher's settings, its errors, and where final records go when they leave memory."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from qubot_fleet.contract.messages import BATCH_MAX, TaskRecord

NS = 1_000_000_000

AUCTIONS: dict[str, int] = {"batch": BATCH_MAX, "single": 1}  # auction name -> tasks per round at most


class UnknownTask(KeyError):
    """No task with that id in the ledger."""


class RequestConflict(ValueError):
    """A request id already names a task with another body; the text names both."""


class Archive(Protocol):
    """Where final records live once they leave the dispatcher's memory (the ledger)."""

    def task(self, task_id: str) -> TaskRecord | None: ...

    def by_request(self, request_id: str) -> TaskRecord | None: ...


@dataclass(frozen=True)
class DispatcherConfig:
    max_attempts: int = 3
    bid_window_s: float = 0.2
    assign_retry_s: float = 0.5
    assign_max_tries: int = 20  # then the attempt counts as lost (the qubot is alive but mute)
    cancel_max_tries: int = 10
    rebid_s: float = 0.5  # wait after an auction nobody won
    hard_decline_limit: int = 3  # auctions in a row that every qubot declined for good ...
    refusal_limit: int = 3  # awards refused for a lasting reason (not "busy"): then the task fails
    unplaceable_s: float = 10.0  # ... over at least this long: then the task fails
    recheck_grace_s: float = 5.0  # a restored task's qubot must show up within this
    underway_within_s: float = 5.0  # an acknowledged attempt must report `started` within this ...
    progress_every_s: float = 15.0  # ... and then some event at least this often, or it is withdrawn
    strikes_limit: int = 2  # strikes (missed deadlines, runs of unanswered bids) before a qubot is benched
    silent_bids_limit: int = 5  # bid requests unanswered in a row that make one strike
    slow_bids_factor: int = 4  # ... times this for a qubot whose state is fresh: slow, not mute
    state_fresh_s: float = 2.0  # a state this recent says the qubot is alive (its bids may be late)
    bench_s: float = 60.0  # how long a benched qubot is left out of auctions
    hold_s: float = (
        10.0  # the lease: while the mainframe's own link is down, a vanished holder keeps its task this long
    )
    vanish_settle_s: float = 0.25  # tokens that go within this of each other are judged together
    keep_final: int = 256  # final records kept in memory (the most recent); the archive has all
    batch_max: int = BATCH_MAX  # tasks in one auction round at most (1: one auction per task)
    epoch: str = ""  # the ledger's epoch, carried by every task id it mints (`task_ids.py`)

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts must be >= 1, got {self.max_attempts}")
        if not 0 < self.bid_window_s <= 60:
            raise ValueError(f"bid window must be in (0, 60] s, got {self.bid_window_s}")
        if not 1 <= self.batch_max <= BATCH_MAX:
            raise ValueError(f"batch_max must be in 1..{BATCH_MAX}, got {self.batch_max}")
        if self.underway_within_s <= 0 or self.progress_every_s <= 0:
            raise ValueError("progress deadlines must be > 0 s")
