"""The dispatcher's records: every live task and the most recent final ones, in creation
order, with the request ids that made them and the next task id.

It owns the one step every rule ends in, a transition (a new state, its history entry,
the record published), and keeps memory flat: final records beyond `keep_final` leave
memory for the `archive` (the ledger), which answers for them from then on.
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from typing import Protocol

from qubot_fleet.contract.messages import FINAL_STATES, HELD_STATES, TaskRecord, TaskTransition
from qubot_fleet.dispatch import task_ids
from qubot_fleet.dispatch.actions import PublishRecord
from qubot_fleet.dispatch.config import UnknownTask


class Archive(Protocol):
    """Where final records live once they leave the dispatcher's memory (the ledger)."""

    def task(self, task_id: str) -> TaskRecord | None: ...

    def by_request(self, request_id: str) -> TaskRecord | None: ...


def holder(rec: TaskRecord) -> tuple[str | None, int]:
    """Who holds the record's current attempt: the qubot of its last award, and that attempt."""
    for step in reversed(rec.history):
        if step.state == "assigned":
            return step.qubot, step.attempt
    return None, 0


class TaskBook:
    def __init__(self, keep_final: int, epoch: str = "") -> None:
        self.keep_final = keep_final
        self.epoch = epoch
        self.tasks: dict[str, TaskRecord] = {}
        self.archive: Archive | None = None
        self._by_request: dict[str, str] = {}
        self._order: dict[str, int] = {}
        self._next = 1
        self._active: set[str] = set()  # ids of tasks not final: what every rule looks at
        self._finals: OrderedDict[str, None] = OrderedDict()  # final tasks still in memory, oldest first
        self._archived: Counter[str] = Counter()  # final tasks that left memory, by state

    def add(self, rec: TaskRecord) -> None:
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

    def next_id(self) -> str:
        return task_ids.mint(self._next, self.epoch)

    def order(self, task_id: str) -> int:
        return self._order[task_id]

    def in_memory(self, request_id: str) -> TaskRecord | None:
        task_id = self._by_request.get(request_id)
        return self.tasks[task_id] if task_id is not None else None

    def archived(self, request_id: str) -> TaskRecord | None:
        return self.archive.by_request(request_id) if self.archive is not None else None

    def knows_request(self, request_id: str) -> bool:
        return request_id in self._by_request

    def get(self, task_id: str) -> TaskRecord:
        rec = self.tasks.get(task_id)
        if rec is None and self.archive is not None:
            rec = self.archive.task(task_id)
        if rec is None:
            raise UnknownTask(task_id)
        return rec

    def live(self) -> list[TaskRecord]:
        return [self.tasks[t] for t in self._active]

    def list(self, state: str | None = None) -> list[TaskRecord]:
        """The tasks in memory (live ones, recent final ones), in creation order."""
        recs = sorted(self.tasks.values(), key=lambda r: self._order[r.task_id])
        return [r for r in recs if state is None or r.state == state]

    def counts(self) -> dict[str, int]:
        return dict(Counter(r.state for r in self.tasks.values()) + self._archived)

    def held_by(self) -> set[str]:
        """The qubots holding a task."""
        return {r.qubot for r in self.live() if r.state in HELD_STATES and r.qubot}

    def move(self, rec: TaskRecord, state: str, now: int, note: str, qubot: str | None = None) -> PublishRecord:
        """The transition: the new state and its history entry; the record to publish."""
        rec.state = state  # type: ignore[assignment]
        rec.qubot = qubot if state != "queued" else None
        rec.updated_ns = now
        rec.history.append(TaskTransition(state=state, stamp_ns=now, qubot=qubot, attempt=rec.attempts, note=note))
        published = PublishRecord(rec.model_copy(deep=True))
        if state in FINAL_STATES:
            self._active.discard(rec.task_id)
            self._retire(rec.task_id)
        return published

    def _retire(self, task_id: str) -> None:
        """A final task joins the recent ones; the oldest beyond `keep_final` leave memory
        (only when there is an archive to read them back from)."""
        self._finals[task_id] = None
        if self.archive is None:
            return
        while len(self._finals) > self.keep_final:
            old, _ = self._finals.popitem(last=False)
            rec = self.tasks.pop(old, None)
            self._order.pop(old, None)
            if rec is not None:
                self._archived[rec.state] += 1
                self._by_request.pop(rec.request_id, None)
