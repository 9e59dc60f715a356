"""What the qubots tell the dispatcher: their tokens, their states and their TaskEvents.

A token going requeues (or, while the link is down, holds) what its qubot held; events
move a task through its states, stale ones are counted, and a late completion of an
earlier attempt is accepted once (rules in the dispatcher's docstring). Part of
`Dispatcher` (`base.py`).
"""

from __future__ import annotations

from qubot_fleet.contract.messages import FINAL_STATES, QubotState, TaskEvent, TaskRecord
from qubot_fleet.nodes.mainframe.actions import Action, Note
from qubot_fleet.nodes.mainframe.base import NS, DispatcherBase
from qubot_fleet.nodes.mainframe.books import holder


class Reports(DispatcherBase):
    # ---- qubots ---------------------------------------------------------------------

    def qubot_appeared(self, qubot: str, now: int) -> list[Action]:
        view = self._view(qubot)
        was = view.alive
        view.alive, view.last_seen_ns = True, now
        if not was:
            self._rebid_at.clear()  # a new qubot may take what nobody could
        return ([] if was else [Note("info", f"qubot {qubot} appeared")]) + self.tick(now)

    def qubot_vanished(self, qubot: str, now: int, link_down: bool = False) -> list[Action]:
        view = self._view(qubot)
        view.alive = False
        if view.state is not None:
            view.state = view.state.model_copy(update={"status": "offline"})
        actions: list[Action] = [Note("warning", f"qubot {qubot} vanished")]
        for key in [k for k, s in self._sends.items() if s.qubot == qubot and s.deadline_ns is None]:
            del self._sends[key]
        for rec in self._live():
            if rec.state in ("assigned", "underway") and rec.qubot == qubot:
                if link_down:
                    actions.append(self._hold(rec, qubot, now))
                else:
                    actions += self._lose(rec.task_id, rec.attempts, qubot, f"{qubot} lost (liveliness)", now)
        return actions + self.tick(now)

    def _hold(self, rec: TaskRecord, qubot: str, now: int) -> Action:
        """The mainframe's link is down: keep the attempt, re-check it when `qubot` returns."""
        self.stats["held"] += 1
        self._queue_send(rec, "run", now, qubot=qubot, deadline=now + int(self.config.hold_s * NS))
        return Note(
            "warning", f"{rec.task_id}: {qubot} out of sight while the link is down; held {self.config.hold_s:g} s"
        )

    def qubot_state(self, state: QubotState, now: int) -> list[Action]:
        view = self._view(state.id)
        before = view.state.status if view.state is not None else None
        view.state, view.last_seen_ns, view.last_state_ns = state, now, now
        if state.status == "idle" and before != "idle":
            self._rebid_at.clear()
        return self.tick(now) if state.status == "idle" and before != "idle" else []

    def _lose(self, task_id: str, attempt: int, qubot: str, reason: str, now: int) -> list[Action]:
        rec = self.tasks.get(task_id)
        if rec is None or rec.state in FINAL_STATES or rec.attempts != attempt or rec.state == "queued":
            return []
        self._drop_sends(task_id, "run")
        if rec.attempts >= self.config.max_attempts:
            rec.error = f"{reason}; gave up after attempt {rec.attempts} of {self.config.max_attempts}"
            return [self._transition(rec, "failed", now, rec.error, qubot=qubot), *self._withdraw_all(rec, now)]
        return [self._transition(rec, "queued", now, f"{reason}; requeued for attempt {rec.attempts + 1}")]

    # ---- the qubots' reports --------------------------------------------------------

    def task_event(self, ev: TaskEvent, now: int) -> list[Action]:
        view = self._view(ev.qubot)
        view.last_seen_ns = now
        rec = self.tasks.get(ev.task_id)
        if rec is not None and ev.event == "completed" and self._late_completion(rec, ev):
            return self._accept_late(rec, ev, now)
        stale = (
            rec is None
            or rec.state in FINAL_STATES
            or holder(rec) != (ev.qubot, ev.attempt)
            or rec.attempts != ev.attempt
            or (rec.state == "queued" and ev.event != "completed")
        )
        if (
            rec is not None
            and rec.state == "canceled"
            and ev.event == "canceled"
            and holder(rec) == (ev.qubot, ev.attempt)
        ):
            return [Note("info", f"{ev.task_id}: {ev.qubot} confirms the cancel")]  # expected, not stale
        if stale or rec is None:
            self.stats["stale-event"] += 1
            return [Note("info", f"stale {ev.event} event for {ev.task_id} attempt {ev.attempt} from {ev.qubot}")]
        self._heard[rec.task_id] = now
        view.strikes = 0
        if ev.event in ("accepted", "started", "progress"):
            # The qubot has it: any unacknowledged Assignment is acknowledged in effect.
            self._drop_sends(rec.task_id, "run")
        if ev.event == "started" and rec.state == "assigned":
            return [self._transition(rec, "underway", now, "started", qubot=ev.qubot)]
        if ev.event == "completed":
            rec.result = ev.result or {}
            return [self._transition(rec, "completed", now, "completed", qubot=ev.qubot)] + self.tick(now)
        if ev.event == "failed":
            rec.error = ev.error or "failed on the qubot"
            rec.result = ev.result or rec.result  # what was done before it failed (a qkd's QBER)
            failed = self._transition(rec, "failed", now, rec.error, qubot=ev.qubot)
            return [failed, *self._withdraw_all(rec, now, skip=(ev.qubot, ev.attempt))] + self.tick(now)
        if ev.event == "canceled":
            return [self._transition(rec, "canceled", now, f"canceled by {ev.qubot}", qubot=ev.qubot)] + self.tick(now)
        if ev.event == "rejected":
            self._drop_sends(rec.task_id, "run")
            self._rebid_at[rec.task_id] = now + int(self.config.rebid_s * NS)
            reason = ev.error or "rejected"
            return [self._transition(rec, "queued", now, f"{ev.qubot} rejected it: {reason}")] + self.tick(now)
        return []

    def _late_completion(self, rec: TaskRecord, ev: TaskEvent) -> bool:
        """A completion of an earlier attempt of a task that is not final yet (see the rules)."""
        if rec.state in FINAL_STATES or (holder(rec) == (ev.qubot, ev.attempt) and rec.attempts == ev.attempt):
            return False
        return (
            any(s.state == "assigned" and s.qubot == ev.qubot and s.attempt == ev.attempt for s in rec.history)
            and ev.attempt < rec.attempts
        )

    def _accept_late(self, rec: TaskRecord, ev: TaskEvent, now: int) -> list[Action]:
        holder = rec.qubot if rec.state in ("assigned", "underway") else None
        self._drop_sends(rec.task_id, "run")
        rec.result = ev.result or {}
        self.stats["late-completion"] += 1
        note = f"late completion of attempt {ev.attempt} by {ev.qubot}"
        if holder is not None:
            note += f"; attempt {rec.attempts} withdrawn from {holder}"
        actions: list[Action] = [self._transition(rec, "completed", now, note, qubot=ev.qubot)]
        if holder is not None:
            self._queue_send(rec, "cancel", now, qubot=holder)
            actions += self._due_sends(now)
        return actions + self.tick(now)
