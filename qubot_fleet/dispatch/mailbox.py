"""The dispatcher's Assignments (run and cancel): queued, sent, retried until an Ack.

A send stays pending until its qubot acknowledges it (a duplicate Ack counts), and is
retried every `assign_retry_s`; a send to a qubot that is not alive waits for it until
its deadline, if it has one. What a refusal or a qubot that never answers means for the
task is the dispatcher's rule: the mailbox says what happened (`Outcome`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from qubot_fleet.contract.messages import Ack, Assignment, TaskRecord
from qubot_fleet.dispatch.actions import SendAssignment
from qubot_fleet.dispatch.config import NS, DispatcherConfig

Key = tuple[str, int, str]  # (task id, attempt, op)


@dataclass
class PendingSend:
    """An Assignment (run or cancel) that has not been acknowledged yet."""

    qubot: str
    assignment: Assignment
    tries: int = 0
    next_ns: int = 0
    in_flight: bool = False
    deadline_ns: int | None = None  # set when the qubot is not (yet) known to be alive


@dataclass(frozen=True)
class Outcome:
    """What one SendAssignment's result did to its send."""

    what: Literal["unknown", "acknowledged", "refused", "given-up", "retrying"]
    key: Key
    tries: int = 0


def snapshot(rec: TaskRecord) -> TaskRecord:
    """What a qubot is sent of a task (to price or to run): all of it, pin included, but its past."""
    snap = rec.model_copy(deep=True)
    snap.history = []
    return snap


class Mailbox:
    def __init__(self, config: DispatcherConfig) -> None:
        self.config = config
        self._sends: dict[Key, PendingSend] = {}

    def queue(self, rec: TaskRecord, op: str, now: int, qubot: str | None = None, deadline: int | None = None) -> None:
        target = qubot or rec.qubot
        if target is None:
            raise ValueError(f"{rec.task_id}: no qubot to send {op} to")  # a dispatcher bug, never input
        assignment = Assignment(task=snapshot(rec), attempt=max(rec.attempts, 1), op=op, stamp_ns=now)
        self._sends[(rec.task_id, assignment.attempt, op)] = PendingSend(
            target, assignment, next_ns=now, deadline_ns=deadline
        )

    def drop(self, task_id: str, op: str | None = None) -> None:
        for key in [k for k in self._sends if k[0] == task_id and (op is None or k[2] == op)]:
            del self._sends[key]

    def drop_for(self, qubot: str) -> None:
        """Sends to `qubot` that would wait for it without a deadline (it is gone)."""
        for key in [k for k, s in self._sends.items() if s.qubot == qubot and s.deadline_ns is None]:
            del self._sends[key]

    def pending(self, key: Key) -> bool:
        return key in self._sends

    def addressees(self) -> set[str]:
        return {s.qubot for s in self._sends.values()}

    def due(self, now: int, alive: Callable[[str], bool]) -> tuple[list[SendAssignment], list[tuple[Key, str]]]:
        """The sends to make now, and the runs whose qubot did not come back by their
        deadline ((key, qubot): those attempts are lost)."""
        out: list[SendAssignment] = []
        expired: list[tuple[Key, str]] = []
        for key, send in list(self._sends.items()):
            if send.in_flight or send.next_ns > now:
                continue
            if not alive(send.qubot):
                if send.deadline_ns is not None and now >= send.deadline_ns:
                    del self._sends[key]
                    if key[2] == "run":
                        expired.append((key, send.qubot))
                continue
            send.in_flight = True
            send.tries += 1
            out.append(SendAssignment(send.qubot, send.assignment))
        return out, expired

    def result(self, qubot: str, assignment: Assignment, ack: Ack | None, now: int) -> Outcome:
        """The outcome of one SendAssignment: an Ack, or none (no reply, an error reply)."""
        key = (assignment.task.task_id, assignment.attempt, assignment.op)
        send = self._sends.get(key)
        if send is None or send.qubot != qubot:
            return Outcome("unknown", key)
        send.in_flight = False
        if ack is not None and (ack.accepted or ack.duplicate):
            del self._sends[key]
            return Outcome("acknowledged", key)
        if ack is not None:
            del self._sends[key]
            return Outcome("refused", key)
        limit = self.config.assign_max_tries if key[2] == "run" else self.config.cancel_max_tries
        if send.tries >= limit:
            del self._sends[key]
            return Outcome("given-up", key, send.tries)
        send.next_ns = now + int(self.config.assign_retry_s * NS)
        return Outcome("retrying", key, send.tries)

    def withdraw_all(
        self, rec: TaskRecord, now: int, alive: Callable[[str], bool], skip: tuple[str, int] | None
    ) -> None:
        """Queue a cancel of every awarded attempt of `rec` but `skip` on the alive qubots
        it went to (one not running it refuses the cancel, which ends that send)."""
        snap = snapshot(rec)
        for step in rec.history:
            run = (step.qubot, step.attempt)
            if step.state != "assigned" or step.qubot is None or run == skip or not alive(step.qubot):
                continue
            key = (rec.task_id, step.attempt, "cancel")
            if key not in self._sends:
                cancel = Assignment(task=snap, attempt=max(step.attempt, 1), op="cancel", stamp_ns=now)
                self._sends[key] = PendingSend(step.qubot, cancel, next_ns=now)
