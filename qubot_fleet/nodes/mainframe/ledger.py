"""The task ledger: one SQLite file (WAL), so a restarted mainframe picks up where it was.

Each record is stored whole, as its wire JSON, with the columns queries need beside it.
`save` commits before it returns, and the node publishes a record only after saving it,
so no one on the mesh ever sees a state the ledger could lose. Rows keep their first
insert's rowid, which is the tasks' creation order (FIFO within a priority).

Schema 2 follows wire contract 2: records carry `pinned`, and so does a column. A schema-1
file is migrated when it is opened: first copied whole beside itself (`<name>.v1`, never
over an existing file), then every record is read the way contract 2 reads a version-1
record (the pin taken from its first history entry) and written back, in one transaction.

Every file has an epoch (`meta.epoch`, drawn when a mainframe first opens it): task ids
carry it (`task_ids.py`), so two ledgers never mint the same id.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable
from pathlib import Path

from qubot_fleet.contract.messages import TaskRecord
from qubot_fleet.contract.traffic import TrafficHolder
from qubot_fleet.dispatch.task_ids import new_epoch

SCHEMA_VERSION = 2

_SCHEMA = """
CREATE TABLE IF NOT EXISTS tasks (
    task_id    TEXT PRIMARY KEY,
    request_id TEXT NOT NULL UNIQUE,
    state      TEXT NOT NULL,
    qubot      TEXT,
    attempts   INTEGER NOT NULL,
    updated_ns INTEGER NOT NULL,
    record     TEXT NOT NULL,
    pinned     TEXT
);
CREATE INDEX IF NOT EXISTS tasks_state ON tasks(state);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS traffic (qubot TEXT PRIMARY KEY, holder TEXT NOT NULL);
"""


class LedgerError(RuntimeError):
    """The ledger file cannot be used (not SQLite, another schema, unreadable)."""


class Ledger:
    """Durable TaskRecords. Use from one thread (the node's loop); close when done."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.migrated_from: int | None = None  # the schema this file had, when it was migrated
        self.backup: Path | None = None  # the copy made before migrating
        if self.path.parent and not self.path.parent.exists():
            raise LedgerError(f"ledger folder does not exist: {self.path.parent}")
        try:
            self._db = sqlite3.connect(str(self.path), isolation_level=None, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: durable across process crashes
            self._db.executescript(_SCHEMA)  # creates nothing in an existing file
            row = self._db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
            if row is None:
                self._db.execute("INSERT INTO meta(key, value) VALUES('schema', ?)", (str(SCHEMA_VERSION),))
            elif row[0] == "1":
                self._migrate_from_1()
            elif row[0] != str(SCHEMA_VERSION):
                raise LedgerError(f"{self.path}: ledger schema {row[0]}, this mainframe reads {SCHEMA_VERSION}")
            self.epoch = self._epoch()
        except sqlite3.DatabaseError as exc:
            raise LedgerError(f"{self.path}: not a usable ledger ({exc})") from None

    def _epoch(self) -> str:
        """The file's epoch, drawn the first time a mainframe opens it (older files too)."""
        row = self._db.execute("SELECT value FROM meta WHERE key='epoch'").fetchone()
        if row is not None:
            return str(row[0])
        epoch = new_epoch()
        self._db.execute("INSERT INTO meta(key, value) VALUES('epoch', ?)", (epoch,))
        return epoch

    def _migrate_from_1(self) -> None:
        """Schema 1 -> 2: keep a copy, add the `pinned` column, rewrite every record."""
        backup = self.path.with_name(self.path.name + ".v1")
        n = 1
        while backup.exists():
            n += 1
            backup = self.path.with_name(f"{self.path.name}.v1.{n}")
        with sqlite3.connect(str(backup)) as copy:
            self._db.backup(copy)
        copy.close()
        self.backup = backup
        rows = self._db.execute("SELECT task_id, record FROM tasks ORDER BY rowid").fetchall()
        records = [TaskRecord.model_validate_json(raw) for _, raw in rows]  # reads version 1
        with self._tx():
            self._db.execute("ALTER TABLE tasks ADD COLUMN pinned TEXT")
            self._db.executemany(
                "UPDATE tasks SET record=?, pinned=? WHERE task_id=?",
                [(r.model_dump_json(), r.pinned, r.task_id) for r in records],
            )
            self._db.execute("UPDATE meta SET value=? WHERE key='schema'", (str(SCHEMA_VERSION),))
        self.migrated_from = 1

    @property
    def journal_mode(self) -> str:
        return str(self._db.execute("PRAGMA journal_mode").fetchone()[0])

    def save(self, records: Iterable[TaskRecord]) -> int:
        """Insert or update records in one transaction; returns how many were written."""
        rows = [
            (r.task_id, r.request_id, r.state, r.qubot, r.attempts, r.updated_ns, r.model_dump_json(), r.pinned)
            for r in records
        ]
        if not rows:
            return 0
        with self._tx():
            self._db.executemany(
                "INSERT INTO tasks(task_id, request_id, state, qubot, attempts, updated_ns, record, pinned) "
                "VALUES(?,?,?,?,?,?,?,?) ON CONFLICT(task_id) DO UPDATE SET state=excluded.state, "
                "qubot=excluded.qubot, attempts=excluded.attempts, updated_ns=excluded.updated_ns, "
                "record=excluded.record, pinned=excluded.pinned",
                rows,
            )
        return len(rows)

    def save_traffic(self, holders: Iterable[TrafficHolder]) -> None:
        """The traffic schedule's rows, replaced whole in one transaction: a restarted
        mainframe knows where a qubot that is gone stood, and what it may have entered."""
        rows = [(h.qubot, h.model_dump_json()) for h in holders]
        with self._tx():
            self._db.execute("DELETE FROM traffic")
            self._db.executemany("INSERT INTO traffic(qubot, holder) VALUES(?, ?)", rows)

    def load_traffic(self) -> list[TrafficHolder]:
        rows = self._db.execute("SELECT holder FROM traffic ORDER BY qubot").fetchall()
        return [TrafficHolder.model_validate_json(raw) for (raw,) in rows]

    def _tx(self) -> _Transaction:
        return _Transaction(self._db)

    def load(self, state: str | None = None) -> list[TaskRecord]:
        """All records (or those in `state`) in creation order."""
        if state is None:
            cur = self._db.execute("SELECT record FROM tasks ORDER BY rowid")
        else:
            cur = self._db.execute("SELECT record FROM tasks WHERE state=? ORDER BY rowid", (state,))
        return [TaskRecord.model_validate_json(row[0]) for row in cur]

    def get(self, task_id: str) -> TaskRecord | None:
        row = self._db.execute("SELECT record FROM tasks WHERE task_id=?", (task_id,)).fetchone()
        return TaskRecord.model_validate_json(row[0]) if row else None

    def by_request(self, request_id: str) -> TaskRecord | None:
        row = self._db.execute("SELECT record FROM tasks WHERE request_id=?", (request_id,)).fetchone()
        return TaskRecord.model_validate_json(row[0]) if row else None

    def latest(self, state: str | None, limit: int) -> list[TaskRecord]:
        """The `limit` newest records (or those in `state`), oldest first."""
        where, args = ("WHERE state=? ", (state, limit)) if state is not None else ("", (limit,))
        rows = self._db.execute(f"SELECT record FROM tasks {where}ORDER BY rowid DESC LIMIT ?", args).fetchall()
        return [TaskRecord.model_validate_json(row[0]) for row in reversed(rows)]

    def count(self) -> dict[str, int]:
        return {s: n for s, n in self._db.execute("SELECT state, COUNT(*) FROM tasks GROUP BY state")}

    def close(self) -> None:
        try:
            self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        except sqlite3.DatabaseError:
            pass
        self._db.close()

    def __enter__(self) -> Ledger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _Transaction:
    """BEGIN IMMEDIATE ... COMMIT, rolled back on any error."""

    def __init__(self, db: sqlite3.Connection) -> None:
        self._db = db

    def __enter__(self) -> None:
        self._db.execute("BEGIN IMMEDIATE")

    def __exit__(self, exc_type: object, *rest: object) -> None:
        try:
            if not exc_type:
                self._db.execute("COMMIT")  # a full disk can raise here, the transaction still open
        finally:
            if self._db.in_transaction:  # an error above: leave the connection clean for the retry
                try:
                    self._db.execute("ROLLBACK")
                except sqlite3.OperationalError:  # SQLite rolled back by itself already
                    pass
