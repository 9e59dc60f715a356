"""What the qubots tell the dispatcher: their tokens, their states and their TaskEvents.

A token going requeues (or, while the link is down, holds) what its qubot held; events
move a task through its states, stale ones are counted, and a late completion of an
earlier attempt is accepted once (rules in the dispatcher's docstring).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable

from qubot_fleet.contract.messages import FINAL_STATES, HELD_STATES, QubotState, TaskEvent, TaskRecord
from qubot_fleet.dispatch.actions import Action, Note
from qubot_fleet.dispatch.config import NS, DispatcherConfig
from qubot_fleet.dispatch.lifecycle import Lifecycle
from qubot_fleet.dispatch.taskbook import holder
from qubot_fleet.tasks.results import BadResult, parse_result

Tick = Callable[[int], list[Action]]


class Reports:
    def __init__(self, config: DispatcherConfig, steps: Lifecycle, stats: Counter[str], tick: Tick) -> None:
        self.config = config
        self.steps = steps
        self.book = steps.book
        self.watch = steps.watch
        self.stats = stats
        self.tick = tick  # the dispatcher's: what a report frees may start a round

    # ---- qubots ---------------------------------------------------------------------

    def appeared(self, qubot: str, now: int) -> list[Action]:
        view = self.watch.view(qubot)
        was = view.alive
        view.alive, view.last_seen_ns = True, now
        if not was:
            self.steps.rounds.now_anyone()  # a new qubot may take what nobody could
        return ([] if was else [Note("info", f"qubot {qubot} appeared")]) + self.tick(now)

    def vanished(self, qubot: str, now: int, link_down: bool = False) -> list[Action]:
        view = self.watch.view(qubot)
        view.alive = False
        if view.state is not None:
            view.state = view.state.model_copy(update={"status": "offline"})
        actions: list[Action] = [Note("warning", f"qubot {qubot} vanished")]
        self.steps.mail.drop_for(qubot)
        for rec in self.book.live():
            if rec.state in HELD_STATES and rec.qubot == qubot:
                if link_down:
                    actions.append(self._hold(rec, qubot, now))
                else:
                    actions += self.steps.lose(rec.task_id, rec.attempts, qubot, f"{qubot} lost (liveliness)", now)
        return actions + self.tick(now)

    def _hold(self, rec: TaskRecord, qubot: str, now: int) -> Action:
        """The mainframe's link is down: keep the attempt, re-check it when `qubot` returns."""
        self.stats["held"] += 1
        self.steps.mail.queue(rec, "run", now, qubot=qubot, deadline=now + int(self.config.hold_s * NS))
        return Note(
            "warning", f"{rec.task_id}: {qubot} out of sight while the link is down; held {self.config.hold_s:g} s"
        )

    def state(self, state: QubotState, now: int) -> list[Action]:
        view = self.watch.view(state.id)
        before = view.state.status if view.state is not None else None
        view.state, view.last_seen_ns, view.last_state_ns = state, now, now
        if state.status == "idle" and before != "idle":
            self.steps.rounds.now_anyone()
            return self.tick(now)
        return []

    # ---- the qubots' reports --------------------------------------------------------

    def task_event(self, ev: TaskEvent, now: int) -> list[Action]:
        view = self.watch.view(ev.qubot)
        view.last_seen_ns = now
        rec = self.book.tasks.get(ev.task_id)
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
        self.watch.heard(rec.task_id, now)
        view.strikes = 0
        move = self.steps.move
        if ev.event in ("accepted", "started", "progress"):
            # The qubot has it: any unacknowledged Assignment is acknowledged in effect.
            self.steps.mail.drop(rec.task_id, "run")
        if ev.event == "started" and rec.state == "assigned":
            return [move(rec, "underway", now, "started", qubot=ev.qubot)]
        if ev.event == "completed":
            rec.result = ev.result or {}
            checked = self._check_result(rec, ev)
            return [*checked, move(rec, "completed", now, "completed", qubot=ev.qubot)] + self.tick(now)
        if ev.event == "failed":
            rec.error = ev.error or "failed on the qubot"
            rec.result = ev.result or rec.result  # what was done before it failed (a qkd's QBER)
            checked = self._check_result(rec, ev)
            failed = move(rec, "failed", now, rec.error, qubot=ev.qubot)
            return [*checked, failed, *self.steps.withdraw_all(rec, now, skip=(ev.qubot, ev.attempt))] + self.tick(now)
        if ev.event == "canceled":
            return [move(rec, "canceled", now, f"canceled by {ev.qubot}", qubot=ev.qubot)] + self.tick(now)
        if ev.event == "rejected":
            self.steps.mail.drop(rec.task_id, "run")
            self.steps.rounds.later(rec.task_id, now + int(self.config.rebid_s * NS))
            reason = ev.error or "rejected"
            return [move(rec, "queued", now, f"{ev.qubot} rejected it: {reason}")] + self.tick(now)
        return []

    def _check_result(self, rec: TaskRecord, ev: TaskEvent) -> list[Action]:
        """A result that fails its kind's model (an old or hostile qubot) is bad input:
        counted, said in one line, and kept in the record as the qubot sent it (it is
        the evidence; readers fall back to its plain fields)."""
        if not ev.result:
            return []
        try:
            parse_result(rec.kind, ev.result)
        except BadResult as exc:
            self.stats["bad-result"] += 1
            return [Note("warning", f"{rec.task_id}: {ev.qubot} sent a bad result, kept as sent: {exc}")]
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
        current = rec.qubot if rec.state in HELD_STATES else None
        self.steps.mail.drop(rec.task_id, "run")
        rec.result = ev.result or {}
        self.stats["late-completion"] += 1
        note = f"late completion of attempt {ev.attempt} by {ev.qubot}"
        if current is not None:
            note += f"; attempt {rec.attempts} withdrawn from {current}"
        actions: list[Action] = [self.steps.move(rec, "completed", now, note, qubot=ev.qubot)]
        if current is not None:
            self.steps.mail.queue(rec, "cancel", now, qubot=current)
            actions += self.steps.due_sends(now)
        return actions + self.tick(now)
