"""The batch auction's two pure steps: who is asked for what, and who wins what.

A round takes the first eligible queued tasks (priority, then arrival), at most one per
free qubot and at most `BATCH_MAX` (and what fits one query's payload), and asks every
free qubot at once, in one query, for its costs of all the round's tasks it may have (a
task's peer is not asked for it; a pinned task goes to its qubot only). The replies are
turned into an N tasks x M qubots cost matrix and the award is a minimum-cost matching
(`hungarian.py`), priority levels first. The dispatcher applies the result; nothing here
holds state between rounds.

Why at most one task per free qubot: a round can place no more than that, and a task
left out keeps its place in the queue, so the oldest tasks are always the ones priced
(no task waits for ever because others are cheaper).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from qubot_fleet.contract.codec import MAX_PAYLOAD
from qubot_fleet.contract.messages import BATCH_MAX, Bid, TaskRecord
from qubot_fleet.dispatch.hungarian import match_by_level
from qubot_fleet.tasks.params import PeerParams

PAYLOAD_BUDGET = MAX_PAYLOAD // 2  # a round's tasks, encoded, in one BidRequest: room to spare


@dataclass
class Round:
    """One round in flight: its tasks (ids, queue order) and what each qubot was asked."""

    number: int
    tasks: tuple[str, ...]
    asked: dict[str, tuple[str, ...]]  # qubot -> the task ids in its BidRequest


@dataclass(frozen=True)
class Award:
    task_id: str
    qubot: str
    cost: float
    bids: int  # valid bids the task had


def peer_of(rec: TaskRecord) -> str | None:
    return rec.params.peer if isinstance(rec.params, PeerParams) else None


def bidders(rec: TaskRecord, free: set[str]) -> tuple[str, ...]:
    """Who may be asked for `rec`: the pinned qubot, else every free one but the task's peer."""
    if rec.pinned is not None:
        return (rec.pinned,) if rec.pinned in free else ()
    return tuple(sorted(free - {peer_of(rec)}))


def pick(
    queued: Sequence[TaskRecord], free: set[str], limit: int, size: Callable[[TaskRecord], int]
) -> list[TaskRecord]:
    """The round's tasks: the first of `queued` (already in serving order) that some free
    qubot may take, at most `limit`, one per free qubot, and within the payload budget."""
    out: list[TaskRecord] = []
    used = 0
    for rec in queued:
        if len(out) >= min(limit, BATCH_MAX, len(free)):
            break
        if not bidders(rec, free):
            continue
        n = size(rec)
        if out and used + n > PAYLOAD_BUDGET:
            break
        out.append(rec)
        used += n
    return out


def asks(recs: Sequence[TaskRecord], free: set[str]) -> dict[str, tuple[str, ...]]:
    """Each free qubot's share of the round: the tasks it may be asked for, in round order."""
    out: dict[str, list[str]] = {}
    for rec in recs:
        for qubot in bidders(rec, free):
            out.setdefault(qubot, []).append(rec.task_id)
    return {q: tuple(ids) for q, ids in sorted(out.items())}


def valid_bids(rnd: Round, bids: Sequence[Bid], can_win: Callable[[str], bool]) -> dict[str, dict[str, float]]:
    """task id -> {qubot: cost} of the bids that count: a cost, from a qubot asked for that
    task, that may still win (alive, holding nothing). A repeated bid keeps the first."""
    out: dict[str, dict[str, float]] = {t: {} for t in rnd.tasks}
    for b in bids:
        if b.declined or b.cost is None or b.task_id not in out:
            continue
        if b.task_id not in rnd.asked.get(b.qubot, ()) or not can_win(b.qubot):
            continue
        out[b.task_id].setdefault(b.qubot, float(b.cost))
    return out


def award(recs: Sequence[TaskRecord], costs: dict[str, dict[str, float]]) -> list[Award]:
    """The minimum-cost matching of `recs` (the round's tasks still queued) to the qubots
    that bid, priority levels highest first; columns are qubots in id order (ties)."""
    qubots = sorted({q for rec in recs for q in costs.get(rec.task_id, {})})
    if not recs or not qubots:
        return []
    col = {q: j for j, q in enumerate(qubots)}
    matrix = np.full((len(recs), len(qubots)), np.inf)
    for i, rec in enumerate(recs):
        for q, c in costs.get(rec.task_id, {}).items():
            matrix[i, col[q]] = c
    got = match_by_level([r.priority for r in recs], matrix)
    return [
        Award(rec.task_id, qubots[j], float(matrix[i, j]), len(costs[rec.task_id]))
        for i, (rec, j) in enumerate(zip(recs, got, strict=True))
        if j is not None
    ]
