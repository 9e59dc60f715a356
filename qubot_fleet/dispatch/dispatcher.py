"""The mainframe's dispatcher: the task lifecycle as a pure state machine.

It is fed events (a submit, a cancel, the bids of an auction, an Ack, a qubot's
TaskEvent, a qubot's token going or coming, whether the mainframe has a router, the
clock ticking) and answers each with actions (`actions.py`) for the node to carry out.
It never reads the clock itself, so a test drives time by passing `now` (integer ns),
and it never blocks. Its parts are objects that own their state, each of one job:
`TaskBook` the records, `Mailbox` the Assignments until acknowledged, `Watch` the
qubots, deadlines and strikes, `Rounds` the open rounds and rebid times, `Links` the
tokens gone and not judged yet; `Lifecycle` takes the steps that concern several of
them and `Reports` turns what qubots say into those steps. This module holds the
requests, the auction rounds and the clock.

The rules every part keeps are the package's (`dispatch/__init__.py`).
"""

from __future__ import annotations

import builtins
from collections import Counter
from collections.abc import Iterable

from qubot_fleet.contract.messages import (
    FINAL_STATES,
    HELD_STATES,
    Ack,
    Assignment,
    Bid,
    QubotState,
    TaskEvent,
    TaskRecord,
    TaskRequest,
    TaskTransition,
)
from qubot_fleet.dispatch import auction
from qubot_fleet.dispatch.actions import Action, Note, PublishRecord, QueryBids
from qubot_fleet.dispatch.admission import same_body
from qubot_fleet.dispatch.config import NS, DispatcherConfig, RequestConflict, UnknownTask
from qubot_fleet.dispatch.lifecycle import Lifecycle
from qubot_fleet.dispatch.links import Links
from qubot_fleet.dispatch.mailbox import Mailbox, snapshot
from qubot_fleet.dispatch.reports import Reports
from qubot_fleet.dispatch.rounds import Rounds
from qubot_fleet.dispatch.taskbook import Archive, TaskBook, holder
from qubot_fleet.dispatch.watch import QubotView, Watch

__all__ = ["Dispatcher", "DispatcherConfig", "QubotView", "RequestConflict", "UnknownTask"]


class Dispatcher:
    def __init__(self, config: DispatcherConfig | None = None) -> None:
        self.config = config or DispatcherConfig()
        self.stats: Counter[str] = Counter()
        self.book = TaskBook(self.config.keep_final, self.config.epoch)
        self.mail = Mailbox(self.config)
        self.watch = Watch(self.config, self.stats)
        self.rounds = Rounds()
        self.links = Links(self.config.vanish_settle_s)
        self.steps = Lifecycle(self.config, self.book, self.mail, self.watch, self.rounds, self.stats)
        self.reports = Reports(self.config, self.steps, self.stats, self.tick)
        self.hold_rounds = False  # set by the node while it takes in a burst of arrivals

    @property
    def tasks(self) -> dict[str, TaskRecord]:
        return self.book.tasks

    @property
    def qubots(self) -> dict[str, QubotView]:
        return self.watch.qubots

    @property
    def archive(self) -> Archive | None:
        return self.book.archive

    @archive.setter
    def archive(self, archive: Archive | None) -> None:
        self.book.archive = archive

    holder = staticmethod(holder)

    # ---- start-up -------------------------------------------------------------------

    def restore(self, records: Iterable[TaskRecord], now: int) -> list[Action]:
        """Load the ledger (in creation order). Queued tasks are dispatched again;
        assigned/underway ones are re-checked by re-sending their Assignment."""
        actions: list[Action] = []
        for rec in records:
            self.book.add(rec)
            if rec.state in HELD_STATES and rec.qubot:
                self.mail.queue(rec, "run", now, deadline=now + int(self.config.recheck_grace_s * NS))
                actions.append(
                    Note("info", f"{rec.task_id}: re-checking {rec.state} attempt {rec.attempts} with {rec.qubot}")
                )
        return actions

    # ---- client requests ------------------------------------------------------------

    def submit(self, req: TaskRequest, now: int) -> tuple[TaskRecord, bool, list[Action]]:
        """A TaskRequest; returns (record, created, actions). A known request_id is not new;
        with another body it raises RequestConflict."""
        rec = self.book.in_memory(req.request_id)
        if rec is not None:
            if not same_body(req, rec):
                self.stats["request-conflict"] += 1
                raise RequestConflict(
                    f"request id {req.request_id!r} is task {rec.task_id} ({rec.kind} "
                    f"{rec.params.model_dump_json()}); this request asks for another task ({req.kind} "
                    f"{req.params.model_dump_json()}): use a new request id"
                )
            self.stats["duplicate-request"] += 1
            return rec, False, []
        old = self.book.archived(req.request_id)
        if old is not None:
            self.stats["duplicate-request"] += 1
            return old, False, []
        note = f"submitted (pinned to {req.qubot})" if req.qubot else "submitted"
        rec = TaskRecord(
            task_id=self.book.next_id(),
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
            history=[TaskTransition(state="queued", stamp_ns=now, attempt=0, note=note)],
        )
        self.book.add(rec)
        return rec, True, [PublishRecord(rec.model_copy(deep=True))] + self.tick(now)

    def knows_request(self, request_id: str) -> bool:
        return self.book.knows_request(request_id)

    def cancel(self, task_id: str, now: int) -> tuple[TaskRecord, list[Action]]:
        rec = self.get(task_id)
        if rec.state in FINAL_STATES:
            return rec, []
        current = rec.qubot if rec.state in HELD_STATES else None
        self.mail.drop(task_id, "run")
        note = "canceled by request" + (f"; withdrawn from {current}" if current else "")
        actions: list[Action] = [self.steps.move(rec, "canceled", now, note, qubot=rec.qubot)]
        if current is not None:
            self.mail.queue(rec, "cancel", now, qubot=current)
            actions += self.steps.due_sends(now)
        return rec, actions

    def get(self, task_id: str) -> TaskRecord:
        return self.book.get(task_id)

    def list(self, state: str | None = None) -> builtins.list[TaskRecord]:
        """The tasks in memory (live ones, recent final ones), in creation order."""
        return self.book.list(state)

    def counts(self) -> dict[str, int]:
        return self.book.counts()

    def benched(self, now: int) -> dict[str, int]:
        return self.watch.benched(now)

    # ---- what the qubots say (reports.py) and the link (links.py) -------------------

    def qubot_appeared(self, qubot: str, now: int) -> builtins.list[Action]:
        if self.links.back(qubot):
            return []  # its token went and came back before it was judged: a blip
        return self.reports.appeared(qubot, now)

    def token_gone(self, qubot: str, now: int) -> builtins.list[Action]:
        """A qubot's token went: judged `vanish_settle_s` from now by `tick`."""
        self.links.gone(qubot, now)
        return []

    def router_link(self, present: bool) -> None:
        """Whether the mainframe's session has a router now (the node looks)."""
        self.links.router(present)

    def qubot_vanished(self, qubot: str, now: int, link_down: bool = False) -> builtins.list[Action]:
        return self.reports.vanished(qubot, now, link_down)

    def qubot_state(self, state: QubotState, now: int) -> builtins.list[Action]:
        return self.reports.state(state, now)

    def task_event(self, ev: TaskEvent, now: int) -> builtins.list[Action]:
        return self.reports.task_event(ev, now)

    def _judge_tokens(self, now: int) -> builtins.list[Action]:
        alive = sum(1 for v in self.watch.qubots.values() if v.alive)
        gone, link_down = self.links.judge(now, alive)
        actions: builtins.list[Action] = []
        for qubot in gone:
            actions += self.reports.vanished(qubot, now, link_down=link_down)
        return actions

    # ---- the auction ----------------------------------------------------------------

    def open_rounds(self) -> tuple[auction.Round, ...]:
        """The rounds waiting for their bids, oldest first."""
        return self.rounds.in_flight()

    def _free(self, now: int) -> set[str]:
        """Alive qubots holding nothing, not benched, and not asked by an open round."""
        return self.watch.ready(now) - self.steps.busy() - self.rounds.asked()

    def _start_round(self, now: int) -> QueryBids | None:
        """The next round, if some queued task no open round prices may go to some free
        qubot no open round asked."""
        free = self._free(now)
        if not free:
            return None
        pricing = self.rounds.pricing()
        queued = [
            r
            for r in self.book.live()
            if r.state == "queued" and r.task_id not in pricing and self.rounds.may_price(r.task_id, now)
        ]
        if not queued:
            return None
        queued.sort(key=lambda r: (-r.priority, self.book.order(r.task_id)))
        snaps: dict[str, TaskRecord] = {}

        def size(rec: TaskRecord) -> int:
            snaps[rec.task_id] = snapshot(rec)
            return len(snaps[rec.task_id].model_dump_json())

        picked = auction.pick(queued, free, self.config.batch_max, size)
        if not picked:
            return None
        rnd = self.rounds.open(tuple(r.task_id for r in picked), auction.asks(picked, free))
        self.stats["rounds"] += 1
        self.stats["round-tasks"] += len(picked)
        tasks = tuple(snaps[r.task_id] for r in picked)
        return QueryBids(rnd.number, tasks, tuple(rnd.asked.items()), self.config.bid_window_s)

    def bids_collected(self, number: int, bids: builtins.list[Bid], now: int) -> builtins.list[Action]:
        """The bids of round `number` (every Bid that arrived in its window, flat)."""
        rnd = self.rounds.close(number)
        if rnd is None:
            return [Note("debug", f"auction {number}: late bids ignored")]
        actions = self.watch.count_bid_silence(rnd.asked, bids, now)
        recs = [self.tasks[t] for t in rnd.tasks if t in self.tasks and self.tasks[t].state == "queued"]
        busy = self.steps.busy()
        costs = auction.valid_bids(rnd, bids, lambda q: self.watch.alive(q) and q not in busy)
        try:
            awards = {a.task_id: a for a in auction.award(recs, costs)}
        except Exception as exc:  # whatever the bids did to the award, the round is retried later, never at once
            return actions + self._round_failed(number, recs, exc, now) + self.steps.due_sends(now) + self.tick(now)
        winners = {a.qubot for a in awards.values()}
        for rec in recs:
            won = awards.get(rec.task_id)
            if won is not None:
                actions += self._award(rec, won, len(recs), now)
            elif winners & set(costs[rec.task_id]):
                self.rounds.placeable(rec.task_id)  # its bidders won other tasks: only outbid
                actions.append(Note("debug", f"{rec.task_id}: outbid in round {number}; next round"))
            else:
                actions += self._no_winner(rec, [b for b in bids if b.task_id == rec.task_id], now)
        return actions + self.steps.due_sends(now) + self.tick(now)

    def _round_failed(
        self, number: int, recs: builtins.list[TaskRecord], exc: Exception, now: int
    ) -> builtins.list[Action]:
        """A round whose award could not be computed: counted, and its tasks priced again
        only after `rebid_s`, so bids that break the arithmetic cannot spin the auction."""
        self.stats["round-failed"] += 1
        for rec in recs:
            self.rounds.later(rec.task_id, now + int(self.config.rebid_s * NS))
        text = f"auction {number}: no award ({type(exc).__name__}: {exc}); {len(recs)} task(s) priced again in "
        return [Note("warning", text + f"{self.config.rebid_s:g} s")]

    def _award(self, rec: TaskRecord, won: auction.Award, round_size: int, now: int) -> builtins.list[Action]:
        self.rounds.placed(rec.task_id)
        rec.attempts += 1
        note = f"won by {won.qubot} at cost {won.cost:g} ({won.bids} bid{'s' if won.bids != 1 else ''})"
        if round_size > 1:
            note += f" in a round of {round_size} tasks"
        actions: builtins.list[Action] = [self.steps.move(rec, "assigned", now, note, qubot=won.qubot)]
        self.mail.queue(rec, "run", now)
        self.watch.heard(rec.task_id, now)
        return actions

    def _no_winner(self, rec: TaskRecord, bids: builtins.list[Bid], now: int) -> builtins.list[Action]:
        self.rounds.later(rec.task_id, now + int(self.config.rebid_s * NS))
        hard = [b for b in bids if b.task_id == rec.task_id and b.declined and (b.reason or "") != "busy"]
        if bids and len(hard) == len(bids):
            n, since = self.rounds.declined_for_good(rec.task_id, now)
            if n >= self.config.hard_decline_limit and now - since >= int(self.config.unplaceable_s * NS):
                reasons = "; ".join(f"{b.qubot}: {b.reason or 'declined'}" for b in sorted(hard, key=lambda b: b.qubot))
                rec.error = f"no qubot can do this task ({reasons})"
                return [self.steps.move(rec, "failed", now, rec.error)]
        else:
            self.rounds.placeable(rec.task_id)
        return [Note("debug", f"{rec.task_id}: no winner among {len(bids)} bid(s); rebid later")]

    # ---- Assignments ----------------------------------------------------------------

    def assign_result(
        self, qubot: str, assignment: Assignment, ack: Ack | None, error: str | None, now: int
    ) -> builtins.list[Action]:
        """The outcome of one SendAssignment: an Ack, or `error` (no reply, error reply)."""
        out = self.mail.result(qubot, assignment, ack, now)
        task_id, attempt, op = out.key
        if out.what == "acknowledged" and op == "run":
            self.watch.heard_again(task_id, now)  # the deadline for `started` runs from the Ack
        if out.what == "refused":
            self.stats["assignment-refused"] += 1
            rec = self.tasks.get(task_id)
            if op == "run" and rec is not None and rec.state == "assigned" and rec.attempts == attempt:
                reason = (ack.reason if ack is not None else None) or "no reason"
                return self.steps.refused(rec, qubot, reason, now) + self.tick(now)
        if out.what == "given-up":
            if op == "run":
                why = f"{qubot} never acknowledged ({out.tries} tries: {error})"
                return self.steps.lose(task_id, attempt, qubot, why, now) + self.tick(now)
            return [Note("warning", f"{task_id}: {qubot} never acknowledged the cancel ({error})")]
        if out.what == "retrying":
            return [Note("info", f"{task_id}: {assignment.op} to {qubot} try {out.tries} failed ({error}); retrying")]
        return self.tick(now)

    # ---- time -----------------------------------------------------------------------

    def tick(self, now: int) -> builtins.list[Action]:
        """Judge the tokens that went, send what is due, withdraw silent attempts, and start
        every round that can start now (unless rounds are held: what arrived together is
        priced together)."""
        actions = self._judge_tokens(now) if self.links.waiting else []
        actions += self.steps.due_sends(now) + self.steps.overdue(now)
        while not self.hold_rounds:
            query = self._start_round(now)
            if query is None:
                break
            actions.append(query)
        return actions
