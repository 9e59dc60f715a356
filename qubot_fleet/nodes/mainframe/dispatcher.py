"""The mainframe's dispatcher: the task lifecycle as a pure state machine.

It is fed events (a submit, a cancel, the bids of an auction, an Ack, a qubot's
TaskEvent, a qubot appearing or vanishing, the clock ticking) and answers each with
actions (`actions.py`) for the node to carry out. It never reads the clock itself, so
a test drives time by passing `now` (integer ns), and it never blocks. It is one class
in parts of one job each (`base.py` names them); this module holds the requests, the
auction rounds, the clock and the transitions.

Rules (the issue's, in the order a task meets them):
- A repeated `request_id` with the same body returns the existing task; nothing new is
  queued. With another body it is a `RequestConflict` naming both.
- Queued tasks are served by priority (higher first), then first come first served.
  One auction round runs at a time; a task no qubot takes right now waits `rebid_s` and
  the next eligible tasks are tried, so a pinned or unplaceable task never blocks the queue.
- Batch auction (`auction.py`, `matching.py`): a round takes the first eligible queued
  tasks in that order, at most one per free qubot and at most `batch_max` (64, the
  contract's `BATCH_MAX`; 1 is the old one-task-at-a-time auction), and asks every free
  alive qubot at once, one query each (its `bids` key), for its costs of all the round's
  tasks it may have; bids arriving within the window count. The award is a minimum-cost
  matching of tasks to qubots: the most tasks placed, then the least total cost, one
  priority level at a time from the highest (a higher-priority task is never left
  unplaced for a lower one a qubot could have taken instead); ties are deterministic
  (qubots in id order: for one task the lowest id wins). Qubots this dispatcher knows to
  hold a task are not asked, nor benched ones, nor a task's peer for that task (the
  other end of a qkd/teleport/superdense task cannot run it: asked, it would bid, win
  and refuse, for ever). A task outbid in its round (its bidders won other tasks) keeps
  its place for the next round. While the node takes in a burst of arrivals (submits,
  tokens, states that came together) it holds rounds (`hold_rounds`) and then ticks
  once, so a burst is priced in one round, not one round per arrival.
- The award makes the record `assigned` with `attempts` + 1 (so `attempts` is the number
  of the current attempt, and the Assignment's `attempt`) and sends the Assignment,
  retried every `assign_retry_s` until an Ack comes (the qubot makes repeats idempotent).
  An award the qubot refuses did not run: `attempts` goes back, so it counts awards that
  ran. A refusal for a lasting reason (anything but "busy") counts toward the task's
  limit instead: after `refusal_limit` of them the task fails with their reasons.
- A task that every qubot asked declines for a lasting reason (anything but "busy": an
  unknown kind, an unreachable goal) in `hard_decline_limit` rounds in a row spanning
  at least `unplaceable_s` fails with their reasons, instead of waiting forever.
- A pinned task (`qubot` in the request) is priced by that qubot only, and only while
  it is alive and free.
- A qubot's liveliness token going returns its assigned/underway tasks to `queued`; the
  next award is attempt `attempts` + 1. A task whose lost attempt was its
  `max_attempts`-th becomes `failed` with the reason.
- Cancel works in every non-final state; a task a qubot holds is also withdrawn from it
  with Assignment op=cancel (retried until acknowledged or the qubot is gone).
- TaskEvents whose (qubot, attempt) is not the record's current holder are stale: they
  are counted and noted, never applied. Every transition appends to `history`.
- A broken link is not a dead qubot: when a token goes while the mainframe's own link
  to the router is down (`link_down`), its holder's attempt is held, not requeued: the
  Assignment is re-sent when the token comes back (the qubot acknowledges it as a
  duplicate, and re-sends its final event if it finished meanwhile), and only if it
  does not come back within `hold_s` is the attempt lost. A blip shorter than that
  costs no attempt and runs nothing twice.
- Progress deadline: an awarded attempt whose Assignment was acknowledged must report
  `started` within `underway_within_s`, and then some event (qubots send `progress`
  every few seconds) at least every `progress_every_s`; a silent holder's attempt is
  withdrawn with op=cancel and the task requeued (it counts as a lost attempt).
- Strikes: a missed deadline is a strike; `strikes_limit` strikes, or
  `silent_bids_limit` bid requests in a row left unanswered within the window (in
  rounds another qubot did answer), bench the
  qubot for `bench_s` (left out of auctions, `status` shows it); an event from it clears
  its strikes, a bid its run of silences.
- A task that fails withdraws every attempt that may still be running (op=cancel to each
  alive qubot an earlier attempt was awarded to: a partition can leave several running).
- Memory: only live tasks and the `keep_final` most recent final ones are kept; older
  final records are dropped from memory (counted by state) and read from the `archive`
  (the ledger) when asked for, so memory stays flat however many tasks have run.
- One exception, a late completion: a `completed` event from an earlier attempt that
  really was awarded to that qubot (e.g. it was cut off by a partition, its task was
  requeued, and it finished anyway) is accepted while the task is not final. The work
  is done, so running it again would only be waste: the record becomes `completed`
  with that result (history keeps both attempts), and the attempt now under way
  elsewhere is withdrawn with op=cancel. Its own later events are then stale.
"""

from __future__ import annotations

import builtins
from collections import Counter, OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field

from qubot_fleet.contract.messages import (
    FINAL_STATES,
    Bid,
    TaskRecord,
    TaskRequest,
    TaskTransition,
)
from qubot_fleet.nodes.mainframe import auction, task_ids
from qubot_fleet.nodes.mainframe.actions import Action, Note, PublishRecord, QueryBids
from qubot_fleet.nodes.mainframe.admission import same_body
from qubot_fleet.nodes.mainframe.base import NS
from qubot_fleet.nodes.mainframe.books import (
    Archive,
    DispatcherConfig,
    QubotView,
    RequestConflict,
    UnknownTask,
    holder,
)
from qubot_fleet.nodes.mainframe.health import Health
from qubot_fleet.nodes.mainframe.reports import Reports
from qubot_fleet.nodes.mainframe.sends import Sends

__all__ = ["Dispatcher", "DispatcherConfig", "QubotView", "RequestConflict", "UnknownTask"]


def _snapshot(rec: TaskRecord) -> TaskRecord:
    """What a qubot is sent of a task: all of it (pin included) but its past."""
    snap = rec.model_copy(deep=True)
    snap.history = []
    return snap


@dataclass
class Dispatcher(Reports, Sends, Health):
    config: DispatcherConfig = field(default_factory=DispatcherConfig)
    tasks: dict[str, TaskRecord] = field(default_factory=dict)
    qubots: dict[str, QubotView] = field(default_factory=dict)
    stats: Counter[str] = field(default_factory=Counter)
    archive: Archive | None = None

    def __post_init__(self) -> None:
        self._by_request: dict[str, str] = {}
        self._order: dict[str, int] = {}
        self._next = 1
        self._auction: auction.Round | None = None
        self._auctions = 0
        self._rebid_at = {}
        self._hard_declines: dict[str, tuple[int, int]] = {}  # rounds in a row, since when
        self._refusals = {}
        self._sends = {}
        self._active = set()
        self._heard = {}
        self._finals: OrderedDict[str, None] = OrderedDict()  # final tasks still in memory, oldest first
        self._archived: Counter[str] = Counter()  # final tasks that left memory, by state
        self.hold_rounds = False  # set by the node while it takes in a burst of arrivals

    # ---- start-up -------------------------------------------------------------------

    def restore(self, records: Iterable[TaskRecord], now: int) -> list[Action]:
        """Load the ledger (in creation order). Queued tasks are dispatched again;
        assigned/underway ones are re-checked by re-sending their Assignment."""
        actions: list[Action] = []
        for rec in records:
            self._add(rec)
            if rec.state in ("assigned", "underway") and rec.qubot:
                self._queue_send(rec, "run", now, deadline=now + int(self.config.recheck_grace_s * NS))
                actions.append(
                    Note("info", f"{rec.task_id}: re-checking {rec.state} attempt {rec.attempts} with {rec.qubot}")
                )
        return actions

    def _add(self, rec: TaskRecord) -> None:
        self.tasks[rec.task_id] = rec
        if rec.state not in FINAL_STATES:
            self._active.add(rec.task_id)
        self._by_request[rec.request_id] = rec.task_id
        parsed = task_ids.number(rec.task_id)
        number = parsed if parsed is not None else self._next
        self._order[rec.task_id] = number
        self._next = max(self._next, number + 1)
        if rec.state in FINAL_STATES:
            self._retire(rec.task_id)

    # ---- client requests ------------------------------------------------------------

    def submit(self, req: TaskRequest, now: int) -> tuple[TaskRecord, bool, list[Action]]:
        """A TaskRequest; returns (record, created, actions). A known request_id is not new;
        with another body it raises RequestConflict."""
        existing = self._by_request.get(req.request_id)
        if existing is not None:
            rec = self.tasks[existing]
            if not same_body(req, rec):
                self.stats["request-conflict"] += 1
                raise RequestConflict(
                    f"request id {req.request_id!r} is task {rec.task_id} ({rec.kind} "
                    f"{rec.params.model_dump_json()}); this request asks for another task ({req.kind} "
                    f"{req.params.model_dump_json()}): use a new request id"
                )
            self.stats["duplicate-request"] += 1
            return rec, False, []
        old = self.archive.by_request(req.request_id) if self.archive is not None else None
        if old is not None:
            self.stats["duplicate-request"] += 1
            return old, False, []
        task_id = task_ids.mint(self._next, self.config.epoch)
        rec = TaskRecord(
            task_id=task_id,
            request_id=req.request_id,
            kind=req.kind,
            params=req.params,
            priority=req.priority,
            pinned=req.qubot,
            state="queued",
            qubot=None,
            attempts=0,
            created_ns=now,
            updated_ns=now,
            history=[
                TaskTransition(
                    state="queued",
                    stamp_ns=now,
                    attempt=0,
                    note=f"submitted (pinned to {req.qubot})" if req.qubot else "submitted",
                )
            ],
        )
        self._add(rec)
        return rec, True, [PublishRecord(rec.model_copy(deep=True))] + self.tick(now)

    holder = staticmethod(holder)

    def knows_request(self, request_id: str) -> bool:
        return request_id in self._by_request

    def cancel(self, task_id: str, now: int) -> tuple[TaskRecord, list[Action]]:
        rec = self.get(task_id)
        if rec.state in FINAL_STATES:
            return rec, []
        actions: list[Action] = []
        holder = rec.qubot if rec.state in ("assigned", "underway") else None
        self._drop_sends(task_id, "run")
        note = "canceled by request" + (f"; withdrawn from {holder}" if holder else "")
        actions.append(self._transition(rec, "canceled", now, note, qubot=rec.qubot))
        if holder is not None:
            self._queue_send(rec, "cancel", now, qubot=holder)
            actions += self._due_sends(now)
        return rec, actions

    def get(self, task_id: str) -> TaskRecord:
        rec = self.tasks.get(task_id)
        if rec is None and self.archive is not None:
            rec = self.archive.task(task_id)
        if rec is None:
            raise UnknownTask(task_id)
        return rec

    def list(self, state: str | None = None) -> list[TaskRecord]:
        """The tasks in memory (live ones, recent final ones), in creation order."""
        recs = sorted(self.tasks.values(), key=lambda r: self._order[r.task_id])
        return [r for r in recs if state is None or r.state == state]

    def counts(self) -> dict[str, int]:
        return dict(Counter(r.state for r in self.tasks.values()) + self._archived)

    # ---- the auction ----------------------------------------------------------------

    def _busy(self) -> set[str]:
        held = {r.qubot for r in self._live() if r.state in ("assigned", "underway") and r.qubot}
        held |= {s.qubot for s in self._sends.values()}
        return held

    def _free(self, now: int | None = None) -> set[str]:
        """Alive qubots holding nothing (and, given `now`, not benched)."""
        alive = {q for q, v in self.qubots.items() if v.alive and (now is None or v.benched_until_ns <= now)}
        return alive - self._busy()

    def _start_round(self, now: int) -> QueryBids | None:
        """The next round, if some queued task may go to some free qubot now."""
        free = self._free(now)
        if not free:
            return None
        queued = [r for r in self._live() if r.state == "queued" and self._rebid_at.get(r.task_id, 0) <= now]
        if not queued:
            return None
        queued.sort(key=lambda r: (-r.priority, self._order[r.task_id]))
        snaps: dict[str, TaskRecord] = {}

        def size(rec: TaskRecord) -> int:
            snaps[rec.task_id] = _snapshot(rec)
            return len(snaps[rec.task_id].model_dump_json())

        picked = auction.pick(queued, free, self.config.batch_max, size)
        if not picked:
            return None
        asked = auction.asks(picked, free)
        self._auctions += 1
        self._auction = auction.Round(self._auctions, tuple(r.task_id for r in picked), asked)
        self.stats["rounds"] += 1
        self.stats["round-tasks"] += len(picked)
        tasks = tuple(snaps[r.task_id] for r in picked)
        return QueryBids(self._auctions, tasks, tuple(asked.items()), self.config.bid_window_s)

    def bids_collected(self, number: int, bids: builtins.list[Bid], now: int) -> builtins.list[Action]:
        """The bids of round `number` (every Bid that arrived in its window, flat)."""
        rnd = self._auction
        if rnd is None or rnd.number != number:
            return [Note("debug", f"auction {number}: late bids ignored")]
        self._auction = None
        actions = self._count_bid_silence(rnd.asked, bids, now)
        recs = [self.tasks[t] for t in rnd.tasks if t in self.tasks and self.tasks[t].state == "queued"]
        busy = self._busy()

        def can_win(qubot: str) -> bool:
            view = self.qubots.get(qubot)
            return view is not None and view.alive and qubot not in busy

        costs = auction.valid_bids(rnd, bids, can_win)
        awards = {a.task_id: a for a in auction.award(recs, costs)}
        for rec in recs:
            won = awards.get(rec.task_id)
            if won is not None:
                actions += self._award(rec, won, len(recs), now)
            elif costs[rec.task_id]:
                self._hard_declines.pop(rec.task_id, None)  # it had bids: placeable, only outbid
                actions.append(Note("debug", f"{rec.task_id}: outbid in round {number}; next round"))
            else:
                actions += self._no_winner(rec, [b for b in bids if b.task_id == rec.task_id], now)
        return actions + self._due_sends(now) + self.tick(now)

    def _award(self, rec: TaskRecord, won: auction.Award, round_size: int, now: int) -> builtins.list[Action]:
        self._hard_declines.pop(rec.task_id, None)
        self._rebid_at.pop(rec.task_id, None)
        rec.attempts += 1
        note = f"won by {won.qubot} at cost {won.cost:g} ({won.bids} bid{'s' if won.bids != 1 else ''})"
        if round_size > 1:
            note += f" in a round of {round_size} tasks"
        actions: builtins.list[Action] = [self._transition(rec, "assigned", now, note, qubot=won.qubot)]
        self._queue_send(rec, "run", now)
        self._heard[rec.task_id] = now
        return actions

    def _no_winner(self, rec: TaskRecord, bids: builtins.list[Bid], now: int) -> builtins.list[Action]:
        self._rebid_at[rec.task_id] = now + int(self.config.rebid_s * NS)
        hard = [b for b in bids if b.task_id == rec.task_id and b.declined and (b.reason or "") != "busy"]
        if bids and len(hard) == len(bids):
            n, since = self._hard_declines.get(rec.task_id, (0, now))
            n += 1
            self._hard_declines[rec.task_id] = (n, since)
            if n >= self.config.hard_decline_limit and now - since >= int(self.config.unplaceable_s * NS):
                reasons = "; ".join(f"{b.qubot}: {b.reason or 'declined'}" for b in sorted(hard, key=lambda b: b.qubot))
                rec.error = f"no qubot can do this task ({reasons})"
                return [self._transition(rec, "failed", now, rec.error)]
        else:
            self._hard_declines.pop(rec.task_id, None)
        return [Note("debug", f"{rec.task_id}: no winner among {len(bids)} bid(s); rebid later")]

    # ---- time -----------------------------------------------------------------------

    def tick(self, now: int) -> builtins.list[Action]:
        """Send what is due, withdraw silent attempts, and start the next round when none
        is running (and rounds are not held: what arrives together is priced together)."""
        actions = self._due_sends(now) + self._overdue(now)
        if self._auction is None and not self.hold_rounds:
            query = self._start_round(now)
            if query is not None:
                actions.append(query)
        return actions

    # ---- transitions ----------------------------------------------------------------

    def _transition(self, rec: TaskRecord, state: str, now: int, note: str, qubot: str | None = None) -> PublishRecord:
        rec.state = state  # type: ignore[assignment]
        rec.qubot = qubot if state != "queued" else None
        rec.updated_ns = now
        rec.history.append(TaskTransition(state=state, stamp_ns=now, qubot=qubot, attempt=rec.attempts, note=note))
        if state not in ("assigned", "underway"):
            self._heard.pop(rec.task_id, None)
        if state in FINAL_STATES:
            self._active.discard(rec.task_id)
            self._rebid_at.pop(rec.task_id, None)
            self._hard_declines.pop(rec.task_id, None)
            self._refusals.pop(rec.task_id, None)
            published = PublishRecord(rec.model_copy(deep=True))
            self._retire(rec.task_id)
            return published
        return PublishRecord(rec.model_copy(deep=True))

    def _retire(self, task_id: str) -> None:
        """A final task joins the recent ones; the oldest beyond `keep_final` leave memory
        (only when there is an archive to read them back from)."""
        self._finals[task_id] = None
        if self.archive is None:
            return
        while len(self._finals) > self.config.keep_final:
            old, _ = self._finals.popitem(last=False)
            rec = self.tasks.pop(old, None)
            self._order.pop(old, None)
            if rec is not None:
                self._archived[rec.state] += 1
                self._by_request.pop(rec.request_id, None)
