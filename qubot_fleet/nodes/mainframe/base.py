"""What the parts of the dispatcher share: the state every rule reads, and the few steps
one part takes through another.

The dispatcher is one state machine, written as one class from parts of one job each
(`dispatcher.py`: requests, rounds, time, transitions; `reports.py`: what qubots say and
whether they are there; `sends.py`: Assignments until acknowledged; `health.py`:
deadlines, strikes and benching). This base declares what they have in common, so each
part type-checks alone; `Dispatcher` fills it in.
"""

from __future__ import annotations

from collections import Counter

from qubot_fleet.contract.messages import TaskRecord
from qubot_fleet.nodes.mainframe.actions import Action, PublishRecord
from qubot_fleet.nodes.mainframe.books import DispatcherConfig, PendingSend, QubotView

NS = 1_000_000_000


class DispatcherBase:
    config: DispatcherConfig
    tasks: dict[str, TaskRecord]
    qubots: dict[str, QubotView]
    stats: Counter[str]
    _sends: dict[tuple[str, int, str], PendingSend]  # (task id, attempt, op) -> the send
    _heard: dict[str, int]  # task id -> when its current holder last showed it works
    _rebid_at: dict[str, int]  # task id -> not in a round before then
    _refusals: dict[str, list[str]]  # lasting refusals of awards, per task
    _active: set[str]  # ids of tasks not final: what every rule looks at

    def tick(self, now: int) -> list[Action]:
        raise NotImplementedError

    def _transition(self, rec: TaskRecord, state: str, now: int, note: str, qubot: str | None = None) -> PublishRecord:
        raise NotImplementedError

    def _lose(self, task_id: str, attempt: int, qubot: str, reason: str, now: int) -> list[Action]:
        raise NotImplementedError

    def _strike(self, qubot: str, why: str, now: int) -> list[Action]:
        raise NotImplementedError

    def _queue_send(
        self, rec: TaskRecord, op: str, now: int, qubot: str | None = None, deadline: int | None = None
    ) -> None:
        raise NotImplementedError

    def _drop_sends(self, task_id: str, op: str | None = None) -> None:
        raise NotImplementedError

    def _due_sends(self, now: int) -> list[Action]:
        raise NotImplementedError

    def _withdraw_all(self, rec: TaskRecord, now: int, skip: tuple[str, int] | None = None) -> list[Action]:
        raise NotImplementedError

    def _live(self) -> list[TaskRecord]:
        return [self.tasks[t] for t in self._active]

    def _view(self, qubot: str) -> QubotView:
        view = self.qubots.get(qubot)
        if view is None:
            view = self.qubots[qubot] = QubotView(qubot)
        return view
