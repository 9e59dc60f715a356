"""The auction's state between rounds: the rounds waiting for their bids, and when each
task may be priced again.

Rounds run side by side, each on qubots and tasks no other open round has, so a task
that arrives while a round waits for a slow bidder is priced at once by the free qubots
that round did not ask. A task nobody took waits `rebid_s` before it is priced again;
a task every asked qubot declines for a lasting reason counts its rounds in a row (the
dispatcher fails it after `hard_decline_limit` of them over `unplaceable_s`).
"""

from __future__ import annotations

from qubot_fleet.dispatch.auction import Round


class Rounds:
    def __init__(self) -> None:
        self.started = 0  # rounds started so far: the next round's number is this + 1
        self._open: dict[int, Round] = {}
        self._rebid_at: dict[str, int] = {}  # task id -> not in a round before then
        self._hard_declines: dict[str, tuple[int, int]] = {}  # task id -> (rounds in a row, since when)

    def open(self, tasks: tuple[str, ...], shares: dict[str, tuple[str, ...]]) -> Round:
        self.started += 1
        rnd = self._open[self.started] = Round(self.started, tasks, shares)
        return rnd

    def close(self, number: int) -> Round | None:
        """The round `number`, no longer open; None if it is not open (late bids)."""
        return self._open.pop(number, None)

    def in_flight(self) -> tuple[Round, ...]:
        """The rounds waiting for their bids, oldest first."""
        return tuple(self._open[n] for n in sorted(self._open))

    def asked(self) -> set[str]:
        """The qubots an open round asked: no other round may ask them now."""
        return {q for rnd in self._open.values() for q in rnd.asked}

    def pricing(self) -> set[str]:
        """The tasks an open round prices."""
        return {t for rnd in self._open.values() for t in rnd.tasks}

    # ---- when a task may be priced again ------------------------------------------------

    def may_price(self, task_id: str, now: int) -> bool:
        return self._rebid_at.get(task_id, 0) <= now

    def later(self, task_id: str, when: int) -> None:
        self._rebid_at[task_id] = when

    def now_anyone(self) -> None:
        """Something changed that may place what nobody could (a qubot came, or went idle)."""
        self._rebid_at.clear()

    def placed(self, task_id: str) -> None:
        self._rebid_at.pop(task_id, None)
        self._hard_declines.pop(task_id, None)

    def placeable(self, task_id: str) -> None:
        """It had bids: whatever else, it is not unplaceable."""
        self._hard_declines.pop(task_id, None)

    def declined_for_good(self, task_id: str, now: int) -> tuple[int, int]:
        """One more round in a row that every asked qubot declined for a lasting reason:
        (rounds in a row, since when)."""
        n, since = self._hard_declines.get(task_id, (0, now))
        self._hard_declines[task_id] = (n + 1, since)
        return n + 1, since

    def forget(self, task_id: str) -> None:
        self._rebid_at.pop(task_id, None)
        self._hard_declines.pop(task_id, None)
