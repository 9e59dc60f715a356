"""The dispatcher's Assignments (run and cancel): queued, sent, retried until an Ack.

A send stays pending until its qubot acknowledges it (a duplicate Ack counts), and is
retried every `assign_retry_s`; the rules for refusals and for qubots that never answer
are the dispatcher's (see its docstring). Part of `Dispatcher` (`base.py`).
"""

from __future__ import annotations

from qubot_fleet.contract.messages import Ack, Assignment, TaskRecord
from qubot_fleet.nodes.mainframe.actions import Action, Note, SendAssignment
from qubot_fleet.nodes.mainframe.base import NS, DispatcherBase
from qubot_fleet.nodes.mainframe.books import PendingSend


class Sends(DispatcherBase):
    # ---- assignments ----------------------------------------------------------------

    def _queue_send(
        self, rec: TaskRecord, op: str, now: int, qubot: str | None = None, deadline: int | None = None
    ) -> None:
        target = qubot or rec.qubot
        if target is None:
            raise ValueError(f"{rec.task_id}: no qubot to send {op} to")  # a dispatcher bug, never input
        snapshot = rec.model_copy(deep=True)
        snapshot.history = []  # the qubot needs the task (and its pin), not its past
        assignment = Assignment(task=snapshot, attempt=max(rec.attempts, 1), op=op, stamp_ns=now)
        self._sends[(rec.task_id, assignment.attempt, op)] = PendingSend(
            target, assignment, next_ns=now, deadline_ns=deadline
        )

    def _drop_sends(self, task_id: str, op: str | None = None) -> None:
        for key in [k for k in self._sends if k[0] == task_id and (op is None or k[2] == op)]:
            del self._sends[key]

    def _due_sends(self, now: int) -> list[Action]:
        out: list[Action] = []
        for key, send in list(self._sends.items()):
            if send.in_flight or send.next_ns > now:
                continue
            view = self.qubots.get(send.qubot)
            if view is None or not view.alive:
                if send.deadline_ns is not None and now >= send.deadline_ns:
                    del self._sends[key]
                    if key[2] == "run":
                        out += self._lose(key[0], key[1], send.qubot, f"{send.qubot} did not come back", now)
                continue
            send.in_flight = True
            send.tries += 1
            out.append(SendAssignment(send.qubot, send.assignment))
        return out

    def assign_result(
        self, qubot: str, assignment: Assignment, ack: Ack | None, error: str | None, now: int
    ) -> list[Action]:
        """The outcome of one SendAssignment: an Ack, or `error` (no reply, error reply)."""
        key = (assignment.task.task_id, assignment.attempt, assignment.op)
        send = self._sends.get(key)
        if send is None or send.qubot != qubot:
            return self.tick(now)
        send.in_flight = False
        if ack is not None and (ack.accepted or ack.duplicate):
            del self._sends[key]
            if key[2] == "run" and key[0] in self._heard:
                self._heard[key[0]] = now  # the deadline for `started` runs from the Ack
            return self.tick(now)
        rec = self.tasks.get(key[0])
        if ack is not None:  # refused
            del self._sends[key]
            self.stats["assignment-refused"] += 1
            if key[2] == "run" and rec is not None and rec.state == "assigned" and rec.attempts == key[1]:
                return self._refused(rec, qubot, ack.reason or "no reason", now) + self.tick(now)
            return self.tick(now)
        limit = self.config.assign_max_tries if key[2] == "run" else self.config.cancel_max_tries
        if send.tries >= limit:
            del self._sends[key]
            if key[2] == "run":
                return self._lose(
                    key[0], key[1], qubot, f"{qubot} never acknowledged ({send.tries} tries: {error})", now
                ) + self.tick(now)
            return [Note("warning", f"{key[0]}: {qubot} never acknowledged the cancel ({error})")]
        send.next_ns = now + int(self.config.assign_retry_s * NS)
        return [Note("info", f"{key[0]}: {assignment.op} to {qubot} try {send.tries} failed ({error}); retrying")]

    def _refused(self, rec: TaskRecord, qubot: str, reason: str, now: int) -> list[Action]:
        """An award its qubot refused: it did not run, so `attempts` goes back; a lasting
        reason (not "busy") counts toward `refusal_limit`, then the task fails."""
        rec.attempts -= 1
        self._rebid_at[rec.task_id] = now + int(self.config.rebid_s * NS)
        if reason.startswith("busy"):
            return [self._transition(rec, "queued", now, f"{qubot} refused: {reason}")]
        seen = self._refusals.setdefault(rec.task_id, [])
        seen.append(f"{qubot}: {reason}")
        if len(seen) >= self.config.refusal_limit:
            rec.error = f"refused {len(seen)} times ({'; '.join(seen)})"
            return [self._transition(rec, "failed", now, rec.error, qubot=qubot)]
        return [
            self._transition(
                rec, "queued", now, f"{qubot} refused: {reason} ({len(seen)} of {self.config.refusal_limit})"
            )
        ]

    def _withdraw_all(self, rec: TaskRecord, now: int, skip: tuple[str, int] | None = None) -> list[Action]:
        """Cancel every awarded attempt of `rec` but `skip` on the alive qubots it went to
        (one not running it refuses the cancel, which ends that send)."""
        snapshot = rec.model_copy(deep=True)
        snapshot.history = []
        for step in rec.history:
            run = (step.qubot, step.attempt)
            view = self.qubots.get(step.qubot) if step.qubot else None
            if step.state != "assigned" or step.qubot is None or run == skip or view is None or not view.alive:
                continue
            key = (rec.task_id, step.attempt, "cancel")
            if key not in self._sends:
                cancel = Assignment(task=snapshot, attempt=max(step.attempt, 1), op="cancel", stamp_ns=now)
                self._sends[key] = PendingSend(step.qubot, cancel, next_ns=now)
        return self._due_sends(now)
