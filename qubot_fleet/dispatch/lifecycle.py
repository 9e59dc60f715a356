"""The steps every rule of the dispatcher ends in: a transition, an attempt lost, an
award refused, the Assignments due, every attempt of a failed task withdrawn.

The parts each own their state (the records in `TaskBook`, the sends in `Mailbox`, the
deadlines and strikes in `Watch`, the rounds in `Rounds`); this is where a step that
concerns several of them is taken, so none reaches into another's.
"""

from __future__ import annotations

from collections import Counter

from qubot_fleet.contract.messages import FINAL_STATES, HELD_STATES, TaskRecord
from qubot_fleet.dispatch.actions import Action, PublishRecord
from qubot_fleet.dispatch.config import NS, DispatcherConfig
from qubot_fleet.dispatch.mailbox import Mailbox
from qubot_fleet.dispatch.rounds import Rounds
from qubot_fleet.dispatch.taskbook import TaskBook
from qubot_fleet.dispatch.watch import Watch


class Lifecycle:
    def __init__(
        self, config: DispatcherConfig, book: TaskBook, mail: Mailbox, watch: Watch, rounds: Rounds, stats: Counter[str]
    ) -> None:
        self.config = config
        self.book = book
        self.mail = mail
        self.watch = watch
        self.rounds = rounds
        self.stats = stats
        self._refusals: dict[str, list[str]] = {}  # lasting refusals of awards, per task

    def move(self, rec: TaskRecord, state: str, now: int, note: str, qubot: str | None = None) -> PublishRecord:
        if state not in HELD_STATES:
            self.watch.forget(rec.task_id)
        if state in FINAL_STATES:
            self.rounds.forget(rec.task_id)
            self._refusals.pop(rec.task_id, None)
        return self.book.move(rec, state, now, note, qubot)

    def busy(self) -> set[str]:
        """Qubots holding a task or with an Assignment pending."""
        return self.book.held_by() | self.mail.addressees()

    def lose(self, task_id: str, attempt: int, qubot: str, reason: str, now: int) -> list[Action]:
        rec = self.book.tasks.get(task_id)
        if rec is None or rec.state in FINAL_STATES or rec.attempts != attempt or rec.state == "queued":
            return []
        self.mail.drop(task_id, "run")
        if rec.attempts >= self.config.max_attempts:
            rec.error = f"{reason}; gave up after attempt {rec.attempts} of {self.config.max_attempts}"
            return [self.move(rec, "failed", now, rec.error, qubot=qubot), *self.withdraw_all(rec, now)]
        return [self.move(rec, "queued", now, f"{reason}; requeued for attempt {rec.attempts + 1}")]

    def due_sends(self, now: int) -> list[Action]:
        sends, expired = self.mail.due(now, self.watch.alive)
        out: list[Action] = list(sends)
        for (task_id, attempt, _), qubot in expired:
            out += self.lose(task_id, attempt, qubot, f"{qubot} did not come back", now)
        return out

    def withdraw_all(self, rec: TaskRecord, now: int, skip: tuple[str, int] | None = None) -> list[Action]:
        self.mail.withdraw_all(rec, now, self.watch.alive, skip)
        return self.due_sends(now)

    def refused(self, rec: TaskRecord, qubot: str, reason: str, now: int) -> list[Action]:
        """An award its qubot refused: it did not run, so `attempts` goes back; a lasting
        reason (not "busy") counts toward `refusal_limit`, then the task fails."""
        rec.attempts -= 1
        self.rounds.later(rec.task_id, now + int(self.config.rebid_s * NS))
        if reason.startswith("busy"):
            return [self.move(rec, "queued", now, f"{qubot} refused: {reason}")]
        seen = self._refusals.setdefault(rec.task_id, [])
        seen.append(f"{qubot}: {reason}")
        if len(seen) >= self.config.refusal_limit:
            rec.error = f"refused {len(seen)} times ({'; '.join(seen)})"
            return [self.move(rec, "failed", now, rec.error, qubot=qubot)]
        note = f"{qubot} refused: {reason} ({len(seen)} of {self.config.refusal_limit})"
        return [self.move(rec, "queued", now, note)]

    def overdue(self, now: int) -> list[Action]:
        """Withdraw every attempt whose holder has been silent past its deadline."""
        held = {
            r.task_id: (r.qubot, r.attempts, r.state)
            for r in self.book.live()
            if r.state in HELD_STATES and r.qubot is not None
        }
        acked = {t for t, (_, attempt, _) in held.items() if not self.mail.pending((t, attempt, "run"))}
        out: list[Action] = []
        for miss in self.watch.overdue(now, held, acked):
            self.stats["missed-deadline"] += 1
            out += self.watch.strike(miss.qubot, f"no {miss.what} on {miss.task_id} for {miss.limit_s:g} s", now)
            reason = f"{miss.qubot} silent for {miss.limit_s:g} s (no {miss.what}); withdrawn"
            out += self.lose(miss.task_id, miss.attempt, miss.qubot, reason, now)
            self.mail.queue(self.book.tasks[miss.task_id], "cancel", now, qubot=miss.qubot)
        return out + (self.due_sends(now) if out else [])
