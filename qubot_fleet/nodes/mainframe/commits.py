"""Records go to the ledger before anyone hears of them, and a commit that fails is kept.

Why a layer of its own: a full disk (`database or disk is full`) must not end the
mainframe. A failed commit keeps the records it held (the latest
state of each task, in first-seen order so rowids stay the creation order), says why
once, and is retried every `retry_s` from the loop; what a retry saves is handed back to
be published, so the rule "saved before published" holds across the outage. While
`blocked` says why, the node refuses new submits with that cause and keeps answering
reads (SQLite reads work on a full disk, and the dispatcher has the live tasks).

A record that cannot be serialised at all is a bug, not an outage: it is dropped,
counted and logged, and the others are saved (one bad record must not stop the ledger).
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Iterable

from qubot_fleet.contract.messages import TaskRecord
from qubot_fleet.nodes.mainframe.ledger import Ledger

log = logging.getLogger("qubot_fleet.mainframe")


class Commits:
    """The ledger's front: `save` and `retry` return the records now safely committed."""

    def __init__(self, ledger: Ledger, retry_s: float = 0.5) -> None:
        self.ledger = ledger
        self.retry_s = retry_s
        self.blocked: str | None = None  # why the last commit failed; None when all is saved
        self.failed_commits = 0
        self.dropped = 0  # records that could not be serialised (a bug): never saved
        self._pending: dict[str, TaskRecord] = {}
        self._retry_at = 0.0

    def save(self, records: Iterable[TaskRecord], now_s: float) -> list[TaskRecord]:
        for rec in records:
            self._pending[rec.task_id] = rec  # a newer state replaces the older, keeping its place
        if self.blocked is not None and now_s < self._retry_at:
            return []
        return self._flush(now_s)

    def retry(self, now_s: float) -> list[TaskRecord]:
        """Called from the loop: try again once `retry_s` has passed since the last failure."""
        if not self._pending or now_s < self._retry_at:
            return []
        return self._flush(now_s)

    def unsaved(self, task_id: str) -> TaskRecord | None:
        return self._pending.get(task_id)

    # the dispatcher's Archive: a record held back by a failed commit is newer than the ledger's

    def task(self, task_id: str) -> TaskRecord | None:
        return self._pending.get(task_id) or self.ledger.get(task_id)

    def by_request(self, request_id: str) -> TaskRecord | None:
        held = next((r for r in self._pending.values() if r.request_id == request_id), None)
        return held or self.ledger.by_request(request_id)

    def latest(self, state: str | None, limit: int) -> list[TaskRecord]:
        """The newest `limit` records (in `state`), held-back ones over the ledger's."""
        merged = {r.task_id: r for r in self.ledger.latest(state, limit)}
        for rec in self._pending.values():
            if state is None or rec.state == state:
                merged[rec.task_id] = rec
            else:
                merged.pop(rec.task_id, None)
        return sorted(merged.values(), key=lambda r: (len(r.task_id), r.task_id))[-limit:]

    @property
    def backlog(self) -> int:
        return len(self._pending)

    def status(self) -> dict[str, object]:
        """For MainframeState: empty while all is well."""
        if self.blocked is None and not self.failed_commits and not self.dropped:
            return {}
        return {
            "blocked": self.blocked,
            "unsaved": len(self._pending),
            "failed_commits": self.failed_commits,
            "dropped": self.dropped,
        }

    def _flush(self, now_s: float) -> list[TaskRecord]:
        batch = list(self._pending.values())
        try:
            try:
                self.ledger.save(batch)
            except sqlite3.Error:
                raise
            except Exception:  # some record cannot be serialised: save the others
                batch = self._serialisable(batch)
                self.ledger.save(batch)
        except sqlite3.Error as exc:
            self.failed_commits += 1
            self._retry_at = now_s + self.retry_s
            if self.blocked is None:
                log.error(
                    "ledger commit failed (%s): %d record(s) held, retrying every %g s", exc, len(batch), self.retry_s
                )
            self.blocked = str(exc)
            return []
        self._pending.clear()
        if self.blocked is not None:
            log.warning(
                "ledger commits again after %d failed attempt(s); %d record(s) saved", self.failed_commits, len(batch)
            )
            self.blocked = None
        return batch

    def _serialisable(self, batch: list[TaskRecord]) -> list[TaskRecord]:
        good = []
        for rec in batch:
            try:
                rec.model_dump_json()
            except Exception as exc:  # a record the contract's bounds should have stopped
                self.dropped += 1
                self._pending.pop(rec.task_id, None)
                log.error("%s: record cannot be serialised, not saved (%s: %s)", rec.task_id, type(exc).__name__, exc)
                continue
            good.append(rec)
        return good
