"""`replay tasks`: every task's life rebuilt from a recording.

Sources, best first: the TaskRecords the mainframe published (`task/<id>`) and replied
with (their `history` is the ledger's own account); then the qubots' TaskEvents and
the mainframe's Assignments, which still tell the story when no record was captured
(a recording made without the mainframe, or one that starts late). Payloads are read
leniently as JSON, so recordings from older or newer versions still give an answer.
"""

from __future__ import annotations

import datetime as dt
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.contract.messages import FINAL_STATES, HELD_STATES
from qubot_fleet.recording.reader import ChannelInfo, Item

_TYPES = {"TaskRecord", "TaskList", "TaskEvent", "Assignment", "Bid"}
_EVENT_STATE = {
    "accepted": "assigned",
    "started": "underway",
    "completed": "completed",
    "failed": "failed",
    "canceled": "canceled",
}


@dataclass
class Transition:
    state: str
    stamp_ns: int
    qubot: str | None = None
    attempt: int | None = None
    note: str | None = None


@dataclass
class TaskLife:
    task_id: str
    kind: str | None = None
    request_id: str | None = None
    priority: int | None = None
    state: str | None = None
    qubot: str | None = None
    attempts: int = 0
    created_ns: int | None = None
    updated_ns: int | None = None
    result: Any = None
    error: str | None = None
    history: list[Transition] = field(default_factory=list)
    observed: list[Transition] = field(default_factory=list)
    events: Counter[str] = field(default_factory=Counter)
    bids: int = 0
    qubots: set[str] = field(default_factory=set)

    def transitions(self) -> list[Transition]:
        if self.history:
            return self.history
        out: list[Transition] = []
        for t in sorted(self.observed, key=lambda t: t.stamp_ns):
            if out and out[-1].state == t.state and out[-1].attempt == t.attempt:
                continue
            out.append(t)
        return out

    @property
    def final_ns(self) -> int | None:
        done = [t.stamp_ns for t in self.transitions() if t.state in FINAL_STATES]
        return done[-1] if done else None

    def to_json(self) -> dict[str, Any]:
        return {
            "task_id": self.task_id,
            "kind": self.kind,
            "request_id": self.request_id,
            "priority": self.priority,
            "state": self.state,
            "qubot": self.qubot,
            "attempts": self.attempts,
            "created_ns": self.created_ns,
            "final_ns": self.final_ns,
            "error": self.error,
            "result": self.result,
            "transitions": [t.__dict__ for t in self.transitions()],
            "events": dict(self.events),
            "bids": self.bids,
            "qubots": sorted(self.qubots),
        }


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _str(value: Any) -> str | None:
    return value if isinstance(value, str) else None


class TaskBook:
    """Fed one message at a time; holds one small record per task, never the messages."""

    def __init__(self) -> None:
        self.tasks: dict[str, TaskLife] = {}

    @staticmethod
    def wants(channel: ChannelInfo) -> bool:
        return channel.type_name in _TYPES and channel.role in ("sample", "query", "reply")

    def _life(self, task_id: Any) -> TaskLife | None:
        if not isinstance(task_id, str) or not task_id:
            return None
        life = self.tasks.get(task_id)
        if life is None:
            life = self.tasks[task_id] = TaskLife(task_id)
        return life

    def feed(self, item: Item) -> None:
        if not self.wants(item.channel):
            return
        obj = item.decoded()
        if not isinstance(obj, dict):
            return
        kind = item.channel.type_name
        if kind == "TaskRecord":
            self._record(obj, item.log_time)
        elif kind == "TaskList":
            for rec in obj.get("tasks") or []:
                if isinstance(rec, dict):
                    self._record(rec, item.log_time)
        elif kind == "TaskEvent":
            self._event(obj, item.log_time)
        elif kind == "Assignment" and item.channel.role == "query":
            task = obj.get("task")
            if not isinstance(task, dict):
                task = {}
            life = self._life(task.get("task_id"))
            if life is not None:
                self._fill(life, task)
                attempt = _int(obj.get("attempt"))
                if attempt is not None:
                    life.attempts = max(life.attempts, attempt)
                parts = item.channel.key.split("/")
                if len(parts) >= 4 and parts[2] == "qubot":
                    life.qubots.add(parts[3])
        elif kind == "Bid" and item.channel.role == "reply":
            life = self._life(obj.get("task_id"))
            if life is not None:
                life.bids += 1

    def _fill(self, life: TaskLife, rec: dict[str, Any]) -> None:
        life.kind = _str(rec.get("kind")) or life.kind
        life.request_id = _str(rec.get("request_id")) or life.request_id
        life.priority = _int(rec.get("priority")) if _int(rec.get("priority")) is not None else life.priority
        created = _int(rec.get("created_ns"))
        if created is not None:
            life.created_ns = created if life.created_ns is None else min(life.created_ns, created)

    def _record(self, rec: dict[str, Any], log_ns: int) -> None:
        life = self._life(rec.get("task_id"))
        if life is None:
            return
        self._fill(life, rec)
        updated = _int(rec.get("updated_ns")) or log_ns
        if life.updated_ns is not None and updated < life.updated_ns:
            return  # an older snapshot (e.g. a list reply) after a newer one
        life.updated_ns = updated
        state = _str(rec.get("state"))
        life.state = state or life.state
        life.qubot = _str(rec.get("qubot")) or life.qubot
        if life.qubot:
            life.qubots.add(life.qubot)
        life.attempts = max(life.attempts, _int(rec.get("attempts")) or 0)
        life.result = rec.get("result", life.result)
        life.error = _str(rec.get("error")) or life.error
        history = rec.get("history")
        if isinstance(history, list) and history and len(history) >= len(life.history):
            life.history = [
                Transition(
                    str(h.get("state")),
                    _int(h.get("stamp_ns")) or 0,
                    _str(h.get("qubot")),
                    _int(h.get("attempt")),
                    _str(h.get("note")),
                )
                for h in history
                if isinstance(h, dict)
            ]
        if state:
            life.observed.append(Transition(state, updated, life.qubot, life.attempts))

    def _event(self, ev: dict[str, Any], log_ns: int) -> None:
        life = self._life(ev.get("task_id"))
        if life is None:
            return
        name = _str(ev.get("event")) or "?"
        life.events[name] += 1
        qubot = _str(ev.get("qubot"))
        if qubot:
            life.qubots.add(qubot)
        state = _EVENT_STATE.get(name)
        if state is None:
            return
        stamp = _int(ev.get("stamp_ns")) or log_ns
        attempt = _int(ev.get("attempt"))
        life.observed.append(Transition(state, stamp, qubot, attempt, _str(ev.get("error"))))
        # events only fill in when no record says otherwise
        if (life.updated_ns is None or stamp >= life.updated_ns) and not life.history:
            life.state = state
            life.qubot = qubot or life.qubot
            life.attempts = max(life.attempts, attempt or 0)
        if name == "completed" and life.result is None:
            life.result = ev.get("result")
        if name == "failed" and life.error is None:
            life.error = _str(ev.get("error"))

    def lives(self) -> list[TaskLife]:
        return sorted(self.tasks.values(), key=lambda t: (t.created_ns or t.updated_ns or 0, t.task_id))

    def state_counts(self) -> dict[str, int]:
        return dict(Counter(t.state or "unknown" for t in self.tasks.values()))


def build(items: Iterable[Item]) -> TaskBook:
    book = TaskBook()
    for item in items:
        book.feed(item)
    return book


def _clock(ns: int | None) -> str:
    if ns is None:
        return "-"
    return dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC).strftime("%H:%M:%S.%f")[:-3]


TASK_HEADERS = ("task", "kind", "state", "qubot", "att", "created", "took s", "life")


def task_rows(book: TaskBook) -> list[list[str]]:
    """A row per task under TASK_HEADERS (the command lays them out)."""
    rows = []
    for t in book.lives():
        trans = t.transitions()
        took = ""
        if t.created_ns is not None and trans:
            took = f"{(trans[-1].stamp_ns - t.created_ns) / 1e9:.2f}"
        life = " > ".join(tr.state + (f"@{tr.qubot}" if tr.qubot and tr.state in HELD_STATES else "") for tr in trans)
        rows.append(
            [
                t.task_id,
                t.kind or "?",
                t.state or "?",
                t.qubot or "-",
                str(t.attempts),
                _clock(t.created_ns),
                took,
                life + (f"  ({t.error})" if t.error else ""),
            ]
        )
    return rows


def summary_line(book: TaskBook) -> str:
    counts = book.state_counts()
    return f"{sum(counts.values())} tasks: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
